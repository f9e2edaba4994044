"""Looking at a trained policy (SPEC Sec. 1, job 3; paper Sec. IV): `quietpaw demo` and `quietpaw play`."""

from pathlib import Path

SHIPPED_POLICY = Path("policies") / "cncp-flat"  # the shipped CNCP policy, relative to the project root
