"""The deploy pre-flight (paper Sec. IV-D; SPEC Sec. 5, "safety first"): before DDS opens, the exact exported
file runs for a few seconds in simulation, and a policy is judged by what it does, not only by its fields.

The policy's own ONNX session (the one deploy will run) drives the full `scene.xml` Go2 (`sim2sim`, PD
torques in the loop at the policy's gains) from the robot's standing pose with the start command and
epsilon of the deploy. It is refused if the robot falls, if an action leaves +-action_clip (a graph
without its clipping, or one that outputs 1e30), or if its joint targets move faster than
`SafetyConfig.max_target_rate` (what the bridge would limit them to).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quietpaw.deploy.contract import ContractError, ExportedPolicy
from quietpaw.deploy.sim2sim import Sim2Sim, Sim2SimConfig

PREFLIGHT_S = 3.0  # simulated seconds: the shipped policies' joint-target speed peaks within them


@dataclass(frozen=True)
class PreflightResult:
    seconds: float  # simulated before it ended (s)
    fell: bool
    max_action: float  # largest |action| (units of action)
    max_target_rate: float  # fastest joint target (rad/s)

    def summary(self) -> str:
        return (f"{self.seconds:.1f} s on scene.xml from standing, {'FELL' if self.fell else 'stood'}, largest "
                f"action {self.max_action:.2f}, joint targets at most {self.max_target_rate:.1f} rad/s")


def run_preflight(policy: ExportedPolicy, velocity: tuple[float, float, float], epsilon: float | None,
                  seconds: float = PREFLIGHT_S) -> PreflightResult:
    """`policy` for `seconds` on the full model from standing with the command `velocity` (vx, vy, yaw rate)."""
    c = policy.contract
    actions: list[np.ndarray] = []
    cfg = Sim2SimConfig(scene="full", duration_s=seconds, settle_s=0.0, vx=velocity[0], vy=velocity[1],
                        yaw_rate=velocity[2], epsilon=epsilon)
    try:
        result = Sim2Sim(policy, cfg).run(on_step=lambda t: actions.append(policy.last_action.copy()))
    finally:
        policy.reset()
    targets = c.default_joint_pos + c.action_scale * np.array(actions).reshape(-1, len(c.joint_names))
    rate = np.abs(np.diff(np.vstack([c.default_joint_pos, targets]), axis=0)) / c.control_dt
    return PreflightResult(len(actions) * c.control_dt, result.fell, float(np.abs(actions).max(initial=0.0)),
                           float(rate.max(initial=0.0)))


def check_preflight(result: PreflightResult, policy: ExportedPolicy, max_target_rate: float) -> None:
    """ContractError naming what the policy did wrong in the pre-flight."""
    c, what = policy.contract, f"pre-flight of {policy.directory}"
    if result.max_action > c.action_clip * (1 + 1e-6):
        raise ContractError(f"{what}: actions reach {result.max_action:.3g}, outside action_clip +-{c.action_clip:g}: "
                            f"the ONNX graph does not clip its output as policy.json says")
    if result.fell:
        raise ContractError(f"{what}: the simulated Go2 fell {result.seconds:.2f} s after the policy took over "
                            f"from standing; nothing was sent to the robot")
    if result.max_target_rate > max_target_rate:
        raise ContractError(f"{what}: joint targets moved at {result.max_target_rate:.1f} rad/s, above the bound "
                            f"{max_target_rate:g} rad/s (safety.max_target_rate)")
