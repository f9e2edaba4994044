"""`quietpaw play` (SPEC Sec. 1, job 3; paper Sec. III-B: one policy, epsilon an input changed at run time).

`PlaySession` is the interactive loop without its window: one Go2 driven by a policy in the
evaluation environment, keys (queued from the viewer's thread, applied before the next policy
step) change epsilon and the velocity command live, and a readout gives the current noise
cost: the normalized cost c_hat (SPEC Sec. 2) of the last second and of the episode so far.
`run_viewer` shows a session in MuJoCo's passive viewer in real time.
"""

from __future__ import annotations

import math
import queue
import time
from collections import deque

import mujoco
import numpy as np
import torch

from quietpaw.config import ConfigError
from quietpaw.demo.policies import PlayPolicy
from quietpaw.task import commands as C
from quietpaw.task.cost import measured_with
from quietpaw.task.env import Go2Env
from quietpaw.task.kinematics import quat_rotate_inverse

# GLFW key codes as the viewer's key callback reports them.
KEY_SPACE, KEY_BACKSPACE, KEY_RIGHT, KEY_LEFT, KEY_DOWN, KEY_UP, KEY_PAGE_UP, KEY_PAGE_DOWN = (
    32, 259, 262, 263, 264, 265, 266, 267)
EPSILON_STEP = 0.1
VX_STEP = 0.25  # m/s
YAW_STEP = 0.2  # rad/s
COST_WINDOW_S = 1.0  # the readout's recent-cost window
PLAY_EPISODE_S = 3600.0  # no time-out while playing; a fall still restarts the episode
KEYS_HELP = "PgUp/PgDn epsilon, Up/Down vx, Left/Right yaw, Space pause, Backspace restart"


class PlaySession:
    """One Go2 under `policy`, commanded live; call `step()` once per policy period."""

    def __init__(self, policy: PlayPolicy, epsilon: float = 0.5, vx: float = 1.0, yaw_rate: float = 0.0,
                 seed: int = 0) -> None:
        if not (isinstance(epsilon, (int, float)) and 0.0 <= epsilon <= 1.0):
            raise ConfigError(f"epsilon = {epsilon!r}: expected a value in [0, 1]")
        cfg = policy.env.evaluation()
        cfg.episode_length_s = PLAY_EPISODE_S
        cfg.cost = measured_with(cfg.cost)  # noise as the demo measures it, whatever the policy trained on
        self.vx_range, self.yaw_range = tuple(cfg.commands.vx), tuple(cfg.commands.yaw_rate)
        for name, value, (lo, hi), unit in (("vx", vx, self.vx_range, "m/s"),
                                            ("yaw_rate", yaw_rate, self.yaw_range, "rad/s")):
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ConfigError(f"{name} = {value!r}: expected a command in the trained range "
                                  f"[{lo:g}, {hi:g}] {unit}")
        self.policy = policy
        self.epsilon, self.vx, self.yaw_rate = float(epsilon), float(vx), float(yaw_rate)
        self.paused = False
        self.falls = 0
        self.env = Go2Env(cfg, 1, seed=seed, num_threads=1)
        self.dt = self.env.dt
        start = 0
        for name, size in self.env.obs_layout:
            if name == "command":
                self._command_obs = slice(start, start + size)
            start += size
        self._keys: queue.SimpleQueue[int] = queue.SimpleQueue()
        self._recent: deque[float] = deque(maxlen=max(1, round(COST_WINDOW_S / self.dt)))
        self.restart()

    # -- input -------------------------------------------------------------------------
    def press(self, keycode: int) -> None:
        """Queue a key (safe to call from the viewer's thread); applied by the next `step()`."""
        self._keys.put(int(keycode))

    def _apply_keys(self) -> None:
        command_changed = False
        while not self._keys.empty():
            key = self._keys.get()
            if key in (KEY_PAGE_UP, KEY_PAGE_DOWN) and self.policy.conditioned:
                step = EPSILON_STEP if key == KEY_PAGE_UP else -EPSILON_STEP
                self.epsilon = round(min(max(self.epsilon + step, 0.0), 1.0), 6)
            elif key in (KEY_UP, KEY_DOWN):
                step = VX_STEP if key == KEY_UP else -VX_STEP
                self.vx = round(min(max(self.vx + step, self.vx_range[0]), self.vx_range[1]), 6)
                command_changed = True
            elif key in (KEY_LEFT, KEY_RIGHT):  # left turns left: positive yaw rate
                step = YAW_STEP if key == KEY_LEFT else -YAW_STEP
                self.yaw_rate = round(min(max(self.yaw_rate + step, self.yaw_range[0]), self.yaw_range[1]), 6)
                command_changed = True
            elif key == KEY_SPACE:
                self.paused = not self.paused
            elif key == KEY_BACKSPACE:
                self.restart()
        if command_changed:
            self._set_command()

    def _set_command(self) -> None:
        # Resets inside Go2Env restore the fixed command, so hold it there; the observation
        # already computed for the next step gets the new command too.
        self.env.fix_commands(self.vx, 0.0, self.yaw_rate)
        self.obs[:, self._command_obs] = torch.from_numpy(self.env.commands.astype(np.float32))

    # -- stepping ----------------------------------------------------------------------
    def restart(self) -> None:
        """A fresh episode at the current commands."""
        self.env.fix_commands(self.vx, 0.0, self.yaw_rate)
        self.obs = self.env.reset()[0]
        self.time_s = 0.0
        self._recent.clear()
        self._episode_cost, self._episode_steps = 0.0, 0

    def step(self) -> bool:
        """Apply queued keys, then one policy step unless paused; True if the robot moved."""
        self._apply_keys()
        if self.paused:
            return False
        eps = torch.full((1,), self.epsilon, dtype=torch.float32)
        result = self.env.step(self.policy.act(self.obs, eps))
        self.obs = result.obs
        cost = float(result.cost[0])
        self._recent.append(cost)
        self.time_s += self.dt
        if bool(result.info["fell"][0]):  # the environment has already reset itself
            self.falls += 1
            self._episode_cost, self._episode_steps = 0.0, 0
            self.time_s = 0.0
        else:
            self._episode_cost += cost
            self._episode_steps += 1
        return True

    # -- what the screen shows -------------------------------------------------------------
    @property
    def recent_cost(self) -> float:
        """Mean per-step normalized cost over the last COST_WINDOW_S (NaN before the first step)."""
        return float(self.env.cfg.cost.normalized(np.mean(self._recent))) if self._recent else math.nan

    @property
    def episode_cost(self) -> float:
        """Normalized cost of the episode so far (NaN before its first step)."""
        if not self._episode_steps:
            return math.nan
        return float(self.env.cfg.cost.normalized(self._episode_cost / self._episode_steps))

    def measured_vx(self) -> float:
        state = self.env.engine.state()
        return float(quat_rotate_inverse(state.base_quat, state.base_lin_vel)[0, 0])

    def readout(self) -> tuple[str, str]:
        """(labels, values): the two columns of the viewer's text overlay."""
        eps = f"{self.epsilon:.2f}" if self.policy.conditioned else "n/a (no epsilon input)"
        rows = (("epsilon", eps), ("vx command", f"{self.env.commands[0, C.VX]:.2f} m/s"),
                ("vx measured", f"{self.measured_vx():.2f} m/s"), ("yaw rate", f"{self.yaw_rate:.2f} rad/s"),
                (f"cost ({COST_WINDOW_S:g} s)", _fmt(self.recent_cost)), ("episode cost", _fmt(self.episode_cost)),
                ("time", f"{self.time_s:.1f} s" + ("  PAUSED" if self.paused else "")), ("falls", str(self.falls)),
                ("keys", KEYS_HELP))
        return "\n".join(r[0] for r in rows), "\n".join(r[1] for r in rows)

    # -- viewer plumbing -------------------------------------------------------------------
    def model(self) -> mujoco.MjModel:
        return self.env.engine.batch.get_model(0)

    def copy_state(self, data: mujoco.MjData) -> None:
        """Write the simulation's current state (derived fields included) into `data`."""
        self.env.engine.batch.get_data(0, data)

    def close(self) -> None:
        self.env.close()


def _fmt(value: float) -> str:
    return f"{value:.4f}" if math.isfinite(value) else "—"


def run_viewer(session: PlaySession) -> None:
    """Show `session` in MuJoCo's passive viewer in real time until the window is closed."""
    import mujoco.viewer

    model = session.model()
    data = mujoco.MjData(model)
    session.copy_state(data)
    try:
        with mujoco.viewer.launch_passive(model, data, key_callback=session.press) as viewer:
            with viewer.lock():
                viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
                viewer.cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
                viewer.cam.distance = 2.0
            deadline = time.perf_counter()
            while viewer.is_running():
                session.step()
                with viewer.lock():
                    session.copy_state(data)
                    viewer.set_texts((None, mujoco.mjtGridPos.mjGRID_TOPLEFT, *session.readout()))
                viewer.sync()
                deadline = max(deadline + session.dt, time.perf_counter() - session.dt)  # never run to catch up
                time.sleep(max(0.0, deadline - time.perf_counter()))
    finally:
        session.close()
