"""`quietpaw play` (SPEC Sec. 1, job 3; paper Sec. III-B: one policy, epsilon an input changed at run time).

`PlaySession` is the interactive loop without its window: one Go2 driven by a policy in the
evaluation environment, keys or requests (queued from a viewer's thread, applied before the next
policy step) change epsilon, the velocity command and the floor live, and a readout gives the
current noise: the normalized cost c_hat (SPEC Sec. 2) of the last second and of the episode so
far, and the simulated microphone's dB(A) over the last second (SPEC Sec. 5) on the chosen floor.
`run_viewer` shows a session in MuJoCo's passive viewer in real time; `quietpaw.demo.web` serves
one to a browser.
"""

from __future__ import annotations

import math
import queue
import re
import time
from collections import deque

import mujoco
import numpy as np
import torch

from quietpaw.audio.level_source import SimulatedMic
from quietpaw.audio.synth import SURFACES, step_log_arrays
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
COST_WINDOW_S = 1.0  # the readout's recent-cost and microphone window
PLAY_EPISODE_S = 3600.0  # no time-out while playing on flat ground; a fall still restarts the episode
KEYS_HELP = "PgUp/PgDn epsilon, Up/Down vx, Left/Right yaw, Space pause, Backspace restart"
REQUESTS = ("epsilon", "vx", "vy", "yaw_rate", "paused", "surface", "restart")  # what `request` may change


class PlaySession:
    """One Go2 under `policy`, commanded live; call `step()` once per policy period."""

    def __init__(self, policy: PlayPolicy, epsilon: float = 0.5, vx: float = 1.0, yaw_rate: float = 0.0,
                 seed: int = 0, vy: float = 0.0, surface: str = "hard") -> None:
        if not (isinstance(epsilon, (int, float)) and 0.0 <= epsilon <= 1.0):
            raise ConfigError(f"epsilon = {epsilon!r}: expected a value in [0, 1]")
        cfg = policy.env.evaluation()
        if cfg.terrain == "flat":  # rough ground keeps the trained episodes: its field holds no longer walk
            cfg.episode_length_s = PLAY_EPISODE_S
        cfg.stall_s = 0.0  # standing still under a strict epsilon is for the user to see, not an episode end
        cfg.cost = measured_with(cfg.cost)  # noise as the demo measures it, whatever the policy trained on
        self.vx_range, self.vy_range = tuple(cfg.commands.vx), tuple(cfg.commands.vy)
        self.yaw_range = tuple(cfg.commands.yaw_rate)
        for name, value, (lo, hi), unit in (("vx", vx, self.vx_range, "m/s"), ("vy", vy, self.vy_range, "m/s"),
                                            ("yaw_rate", yaw_rate, self.yaw_range, "rad/s")):
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ConfigError(f"{name} = {value!r}: expected a command in the trained range "
                                  f"[{lo:g}, {hi:g}] {unit}")
        self.policy = policy
        self.epsilon, self.vx, self.vy, self.yaw_rate = float(epsilon), float(vx), float(vy), float(yaw_rate)
        self.mic = SimulatedMic(COST_WINDOW_S, surface)  # ValueError names an unknown floor
        self.surface = surface
        self.clock_s = 0.0  # simulated time since the session began (the microphone's clock), s
        self.paused = False
        self.falls = 0
        self.env = Go2Env(cfg, 1, seed=seed, num_threads=1)
        self.dt = self.env.dt
        start = 0
        for name, size in self.env.obs_layout:
            if name == "command":
                self._command_obs = slice(start, start + size)
            start += size
        self._inputs: queue.SimpleQueue[int | dict] = queue.SimpleQueue()
        self._recent: deque[float] = deque(maxlen=max(1, round(COST_WINDOW_S / self.dt)))
        self.restart()

    # -- input -------------------------------------------------------------------------
    def press(self, keycode: int) -> None:
        """Queue a key (safe to call from the viewer's thread); applied by the next `step()`."""
        self._inputs.put(int(keycode))

    def request(self, **changes) -> None:
        """Queue absolute changes (safe from any thread), applied by the next `step()`: epsilon, vx, vy,
        yaw_rate (clamped to [0, 1] and the trained ranges), paused, surface (a floor of
        `quietpaw.audio.synth.SURFACES`), restart=True (a fresh episode)."""
        unknown = sorted(set(changes) - set(REQUESTS))
        if unknown:
            raise ValueError(f"request {unknown}: expected some of {', '.join(REQUESTS)}")
        if "surface" in changes and changes["surface"] not in SURFACES:
            raise ValueError(f"surface {changes['surface']!r} is not one of {sorted(SURFACES)}")
        self._inputs.put(dict(changes))

    def _key_changes(self, key: int) -> dict:
        if key in (KEY_PAGE_UP, KEY_PAGE_DOWN):
            return {"epsilon": self.epsilon + (EPSILON_STEP if key == KEY_PAGE_UP else -EPSILON_STEP)}
        if key in (KEY_UP, KEY_DOWN):
            return {"vx": self.vx + (VX_STEP if key == KEY_UP else -VX_STEP)}
        if key in (KEY_LEFT, KEY_RIGHT):  # left turns left: positive yaw rate
            return {"yaw_rate": self.yaw_rate + (YAW_STEP if key == KEY_LEFT else -YAW_STEP)}
        if key == KEY_SPACE:
            return {"paused": not self.paused}
        return {"restart": True} if key == KEY_BACKSPACE else {}

    def _apply_inputs(self) -> None:
        command_changed = restart = False
        while not self._inputs.empty():
            item = self._inputs.get()
            changes = self._key_changes(item) if isinstance(item, int) else item
            if "epsilon" in changes and self.policy.conditioned:
                self.epsilon = round(min(max(float(changes["epsilon"]), 0.0), 1.0), 6)
            for name, (lo, hi) in (("vx", self.vx_range), ("vy", self.vy_range), ("yaw_rate", self.yaw_range)):
                if name in changes:
                    setattr(self, name, round(min(max(float(changes[name]), lo), hi), 6))
                    command_changed = True
            if "paused" in changes:
                self.paused = bool(changes["paused"])
            if "surface" in changes and changes["surface"] != self.surface:
                self.surface = changes["surface"]
                self.mic = SimulatedMic(COST_WINDOW_S, self.surface)
                self.mic.restart(self.clock_s)  # a window heard on one floor only
            restart |= bool(changes.get("restart"))
        if restart:
            self.restart()
        elif command_changed:
            self._set_command()

    def _set_command(self) -> None:
        # Resets inside Go2Env restore the fixed command, so hold it there; the observation
        # already computed for the next step gets the new command too.
        self.env.fix_commands(self.vx, self.vy, self.yaw_rate)
        self.obs[:, self._command_obs] = torch.from_numpy(self.env.commands.astype(np.float32))

    # -- stepping ----------------------------------------------------------------------
    def restart(self) -> None:
        """A fresh episode at the current commands."""
        self.env.fix_commands(self.vx, self.vy, self.yaw_rate)
        self.obs = self.env.reset()[0]
        self.time_s = 0.0
        self._recent.clear()
        self.mic.restart(self.clock_s)
        self._episode_cost, self._episode_steps = 0.0, 0

    def step(self) -> bool:
        """Apply queued inputs, then one policy step unless paused; True if the robot moved."""
        self._apply_inputs()
        if self.paused:
            return False
        eps = torch.full((1,), self.epsilon, dtype=torch.float32)
        result = self.env.step(self.policy.act(self.obs, eps))
        self.obs = result.obs
        cost = float(result.cost[0])
        self._recent.append(cost)
        self._hear()
        self.time_s += self.dt
        self.clock_s += self.dt
        if bool(result.done[0]):  # a fall or a time-out: the environment has already reset itself
            self.falls += int(result.info["fell"][0])
            self._episode_cost, self._episode_steps = 0.0, 0
            self.time_s = 0.0
            self.mic.restart(self.clock_s)
        else:
            self._episode_cost += cost
            self._episode_steps += 1
        return True

    def _hear(self) -> None:
        """The last policy step's footsteps into the microphone (the trunk held over the substeps, as
        `quietpaw.demo.clip` records it)."""
        sub = self.env.last_substeps
        base = np.broadcast_to(self.env.last_state.base_pos[:, None], sub.foot_pos.shape[:2] + (3,))
        arrays = step_log_arrays(self.env.last_events, sub.foot_pos, base)
        self.mic.hear(self.clock_s, self.env.engine.physics_dt, {key: value[0] for key, value in arrays.items()})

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

    @property
    def level_db(self) -> float | None:
        """The microphone's footstep L_Aeq over the last COST_WINDOW_S, dB(A) (-inf: silent; None: less
        than a window heard since the last restart, fall or change of floor)."""
        return self.mic.level_db(self.clock_s)

    def measured_vx(self) -> float:
        return float(self.measured_velocity()[0])

    def measured_velocity(self) -> np.ndarray:
        """The trunk's velocity in its own frame (vx, vy, vz), m/s."""
        state = self.env.engine.state()
        return quat_rotate_inverse(state.base_quat, state.base_lin_vel)[0]

    def readout(self) -> tuple[str, str]:
        """(labels, values): the two columns of the viewer's text overlay."""
        eps = f"{self.epsilon:.2f}" if self.policy.conditioned else "n/a (no epsilon input)"
        rows = (("epsilon", eps), ("vx command", f"{self.env.commands[0, C.VX]:.2f} m/s"),
                ("vx measured", f"{self.measured_vx():.2f} m/s"), ("yaw rate", f"{self.yaw_rate:.2f} rad/s"),
                (f"cost ({COST_WINDOW_S:g} s)", _fmt(self.recent_cost)), ("episode cost", _fmt(self.episode_cost)),
                (f"level ({COST_WINDOW_S:g} s, {self.surface})", format_level(self.level_db)),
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


def format_level(level_db: float | None) -> str:
    """A microphone reading as the screens show it."""
    if level_db is None:
        return "—"
    return f"{level_db:.1f} dB(A)" if math.isfinite(level_db) else "silent"


def require_display() -> None:
    """Refuse, in one line, a machine where MuJoCo's viewer cannot open a window (GLFW finds no display),
    before anything loads; without it the viewer prints GLFW's error and returns at once."""
    import warnings

    import glfw

    with warnings.catch_warnings(record=True) as caught:  # GLFW reports why as a Python warning
        warnings.simplefilter("always")
        opened = glfw.init()
    if not opened:
        # GLFW's text stands quoted as bytes in the warning: "(65550) b'X11: The DISPLAY ... missing'"
        why = "; ".join(re.sub(r"^\(\d+\) b'(.*)'$", r"\1", str(w.message)) for w in caught)
        why = why or "GLFW could not initialise"
        raise OSError(f"no display for the MuJoCo viewer ({why}); watch in a browser instead: add --web")
    glfw.terminate()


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
