"""Each test process's own DDS domains (shared by the DDS test modules): a block of BLOCK ids in 10..231 (232 up:
DDS ports past 65535), a different block for each pytest-xdist worker (gw0, gw1, ...; worker 0 without xdist),
the blocks of one run shifted by its id so that two runs side by side seldom meet."""

import os
import zlib

FIRST, LAST = 10, 231
BLOCK = 6  # test_deploy's 5 domains and test_sdk_robot's one


def worker_domains() -> range:
    """The ids this process may use: BLOCK of them, none shared with another worker of the same run."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    shift = zlib.crc32(run.encode()) if run else os.getpid()
    blocks = (LAST - FIRST + 1) // BLOCK
    start = FIRST + (shift + worker) % blocks * BLOCK
    return range(start, start + BLOCK)
