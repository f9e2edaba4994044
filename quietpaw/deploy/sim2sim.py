"""Sim-to-sim transfer of the deployed policy (paper Sec. IV-D; SPEC Sec. 5): the exported ONNX on the
full `scene.xml` Go2 at a finer physics step, PD torques computed in the loop, epsilon and velocity
changeable while it runs.

The model is the project's (`go2.build_spec`, actuators made torque motors by
`go2.torque_motor_model`); every physics step applies tau = clip(kp (q* - q) - kd qd, +-limit)
with the policy's gains, as the robot's motor drivers do, and the policy runs at the contract's
control period. The noise is measured from every physics step with the acoustic cost
(`quietpaw.task.cost`, constants from policy.json; the default acoustic constants for a policy
exported with another form) and the simulated microphone (`quietpaw.audio.synth`, on the floor
`surface`), which also gives the sliding-window level every policy step (`SimulatedMic`). With a
governor (`quietpaw.deploy.governor`) that level sets epsilon and may lower the speed. One CSV row
per policy step; the summary holds c_hat, its dB level, the microphone's dB(A), the mean normal
touchdown speed, the cadence and the peak contact force.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from quietpaw.audio import synth
from quietpaw.audio.level_source import SimulatedMic, check_window
from quietpaw.config import ConfigError, save_csv
from quietpaw.deploy.contract import ExportedPolicy, Measured, projected_gravity
from quietpaw.deploy.governor import Governor, GovernorConfig, governor_for
from quietpaw.deploy.level_model import LevelModel
from quietpaw.robots.go2 import FEET
from quietpaw.sim import go2
from quietpaw.task import cost as cost_mod
from quietpaw.task.commands import COMMAND_LIMITS
from quietpaw.validate import at_least, in_range

CSV_COLUMNS = (("t", "epsilon", "vx_cmd", "vy_cmd", "yaw_rate_cmd", "vx", "vy", "yaw_rate", "base_height", "tilt")
               + tuple(f"force_{f}" for f in FEET) + tuple(f"touchdown_{f}" for f in FEET)
               + ("cost", "tracking_error", "level_db", "target_db", "vx_request", "unreachable"))
# touchdown_*: normal touchdown speed (m/s); cost: c_t of the step; level_db: the mic over the last db_window_s
# (dB(A), footsteps only; NaN before settle_s + db_window_s); target_db, unreachable (0/1): the governor's (NaN
# without one); vx_request: the operator's vx, which the governor may lower to vx_cmd
Schedule = tuple[tuple[float, float], ...]
# Bounds that keep a run finite: at most 10 simulated minutes, and physics steps of at least 0.5 ms (at most
# 1.2 million steps, minutes of CPU; --duration 1e9 or --physics-dt 1e-7 never ended).
MAX_DURATION_S = 600.0
MIN_PHYSICS_DT = 0.0005


def parse_schedule(text: str, name: str = "schedule") -> Schedule:
    """'t0:v0,t1:v1,...' (s, value; times >= 0, strictly increasing) as ((t0, v0), (t1, v1), ...)."""
    events = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            t, v = float(parts[0]), float(parts[1])
        except ValueError:
            raise ConfigError(f"{name}: {item.strip()!r} is not TIME:VALUE (e.g. '0:1.0,10:0.0')") from None
        if not (math.isfinite(t) and math.isfinite(v)) or t < 0:
            raise ConfigError(f"{name}: {item.strip()!r}: expected a time >= 0 s and a finite value")
        if events and t <= events[-1][0]:
            raise ConfigError(f"{name}: times must increase, got {t:g} s after {events[-1][0]:g} s")
        events.append((t, v))
    return tuple(events)


@dataclass
class Sim2SimConfig:
    """One sim-to-sim run.

    scene: "full" (scene.xml, default) or "mjx" (scene_mjx.xml, the training model).
    physics_dt: physics step (s); the policy's control_dt must be a whole multiple of it.
    duration_s: simulated time (s).  settle_s: tracking error is averaged after this time (s).
    vx, vy, yaw_rate: velocity command (m/s, m/s, rad/s) at the start.
    epsilon: constraint level at the start; None: the middle of the policy's range.
    epsilon_schedule / vx_schedule: (time s, value) events that set epsilon / vx while running.
    max_tilt: the run stops as a fall when the trunk leans more than this (rad).
    init_height: trunk height at the start (m); the robot drops onto its feet in the default pose.
    surface: the floor the simulated microphone hears (`synth.SURFACES`; acoustics only, the physics
        floor is the model's).  db_window_s: the microphone's sliding window (s); it listens from settle_s.
    governor: hold a dB(A) target by setting epsilon (None: epsilon as given).  floor_calibration: the
        governor's floor model (`quietpaw calibrate-surface`); None: `governor.prior_model`.
    """

    scene: str = "full"
    physics_dt: float = 0.002
    duration_s: float = 20.0
    settle_s: float = 2.0
    vx: float = 1.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    epsilon: float | None = None
    epsilon_schedule: Schedule = ()
    vx_schedule: Schedule = ()
    max_tilt: float = 1.0
    init_height: float = 0.34
    surface: str = "hard"
    db_window_s: float = 1.0
    governor: GovernorConfig | None = None
    floor_calibration: LevelModel | None = None

    def __post_init__(self) -> None:
        synth.get_surface(self.surface)
        check_window(self.db_window_s)
        if self.governor is not None and (self.epsilon is not None or self.epsilon_schedule):
            raise ConfigError("a dB target sets epsilon itself: give no epsilon or epsilon schedule with it")
        if self.floor_calibration is not None and self.governor is None:
            raise ConfigError("a floor calibration is for the governor: give a dB target with it")
        # The whole-multiple rule of Sim2Sim bounds the physics step from above.
        at_least("physics_dt", self.physics_dt, MIN_PHYSICS_DT,
                 f"a physics step of at least {MIN_PHYSICS_DT:g} s (the full model is stable at 0.002 s)", unit="s")
        in_range("duration_s", self.duration_s, 0.0, MAX_DURATION_S, f"a time in (0, {MAX_DURATION_S:g}] s",
                 open_lo=True, unit="s")
        in_range("settle_s", self.settle_s, 0.0, self.duration_s, f"a time in [0, duration_s = {self.duration_s:g}) s",
                 open_hi=True, unit="s")
        commands = [("vx", self.vx), ("vy", self.vy), ("yaw_rate", self.yaw_rate)]
        commands += [("vx", v) for _, v in self.vx_schedule]
        for name, value in commands:  # what the policies were trained on
            limit = COMMAND_LIMITS[name]
            in_range(name, value, -limit, limit, f"a command within +-{limit:g} (the training command range)")


@dataclass
class LiveCommand:
    """What an operator may change while the simulation runs (viewer keys, schedules)."""

    vx: float
    vy: float
    yaw_rate: float
    epsilon: float | None
    events: list[tuple[float, str, float]] = field(default_factory=list)  # (time, name, value), pending


@dataclass
class Sim2SimResult:
    rows: list[tuple[float, ...]]  # one per policy step, CSV_COLUMNS
    fell: bool
    summary: dict[str, float]
    governor_events: list[tuple[float, str]] = field(default_factory=list)  # (t s, what the governor reported)

    def write_csv(self, path: str | os.PathLike) -> None:
        save_csv(path, CSV_COLUMNS, ([f"{v:.6g}" for v in row] for row in self.rows))

    def columns(self) -> dict[str, np.ndarray]:
        """The rows as one array per CSV column."""
        a = np.array(self.rows, dtype=np.float64).reshape(-1, len(CSV_COLUMNS))
        return {name: a[:, i] for i, name in enumerate(CSV_COLUMNS)}


class Sim2Sim:
    """The exported policy on a Go2 model with PD torques in the loop."""

    def __init__(self, policy: ExportedPolicy, cfg: Sim2SimConfig) -> None:
        c = policy.contract
        decimation = c.control_dt / cfg.physics_dt
        if abs(decimation - round(decimation)) > 1e-6 or round(decimation) < 1:
            raise ConfigError(f"physics_dt = {cfg.physics_dt} s: the policy's control_dt {c.control_dt} s must be "
                              f"a whole multiple of it")
        self.policy, self.cfg, self.decimation = policy, cfg, int(round(decimation))
        self.initial_epsilon = c.check_epsilon(cfg.epsilon)
        for _, value in cfg.epsilon_schedule:
            c.check_epsilon(value)
        self.model = go2.torque_motor_model(cfg.scene, cfg.physics_dt)
        self.data = mujoco.MjData(self.model)
        ix = go2.ModelIndex.of(self.model)
        self.qpos_adr, self.qvel_adr, self.act = ix.joints(c.joint_names)  # action order, by name
        self.index = ix
        self.cost_cfg = cost_mod.measured_with(cost_mod.CostConfig(**c.noise_cost))
        self.mass = float(self.model.body_subtreemass[self.model.body("base").id])
        self.governor()  # a policy without an epsilon input is refused here, before the run

    def governor(self) -> Governor | None:
        """A fresh governor for one run, or None."""
        cfg = self.cfg
        return None if cfg.governor is None else governor_for(cfg.governor, cfg.floor_calibration, self.policy.contract)

    def reset(self) -> None:
        m, d, c = self.model, self.data, self.policy.contract
        mujoco.mj_resetData(m, d)
        d.qpos[0:3] = (0.0, 0.0, self.cfg.init_height)
        d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        d.qpos[self.qpos_adr] = c.default_joint_pos
        mujoco.mj_forward(m, d)
        self.policy.reset()

    def measure(self) -> Measured:
        d = self.data
        quat = d.qpos[3:7].copy()
        inv = np.empty(4)
        mujoco.mju_negQuat(inv, quat)
        lin = np.empty(3)
        mujoco.mju_rotVecQuat(lin, d.qvel[0:3], inv)
        return Measured(d.qpos[self.qpos_adr].copy(), d.qvel[self.qvel_adr].copy(), d.qvel[3:6].copy(),
                        projected_gravity(quat), lin)

    def live_command(self) -> LiveCommand:
        cfg = self.cfg
        events = sorted([(t, "epsilon", v) for t, v in cfg.epsilon_schedule]
                        + [(t, "vx", v) for t, v in cfg.vx_schedule])
        return LiveCommand(cfg.vx, cfg.vy, cfg.yaw_rate, self.initial_epsilon, events)

    def run(self, live: LiveCommand | None = None, on_step=None) -> Sim2SimResult:
        """Simulate cfg.duration_s; `on_step(t)` is called after each policy step (viewer sync)."""
        cfg, m, d, c = self.cfg, self.model, self.data, self.policy.contract
        live = live or self.live_command()
        self.reset()
        S, ix = self.decimation, self.index
        contact = np.zeros((1, S, 4), dtype=bool)
        force, normal_force = np.zeros((1, S, 4)), np.zeros((1, S, 4))
        foot_vel, foot_pos = np.zeros((1, S, 4, 3)), np.zeros((1, S, 4, 3))
        log = {k: [] for k in synth.LOG_FIELDS}
        prev_contact, prev_vel = np.zeros((1, 4), dtype=bool), np.zeros((1, 4, 3))
        touch = ix.touch[0]  # the trunk's contact sensor
        mic, governor = SimulatedMic(cfg.db_window_s, cfg.surface), self.governor()
        mic.restart(cfg.settle_s)
        level, target, unreachable = None, math.nan, math.nan
        rows, fell = [], False
        for k in range(int(round(cfg.duration_s / c.control_dt))):
            t = k * c.control_dt
            while live.events and live.events[0][0] <= t + 1e-9:
                _, name, value = live.events.pop(0)
                setattr(live, name, value)
            epsilon, vx, vy = live.epsilon, live.vx, live.vy
            if governor is not None:
                speed = math.hypot(live.vx, live.vy)
                out = governor.update(t, level, speed)
                scale = out.speed / speed if speed > 0 else 1.0
                epsilon, vx, vy = out.epsilon, live.vx * scale, live.vy * scale
                target, unreachable = governor.target_db, float(out.unreachable)
            command = c.command(vx, vy, live.yaw_rate)
            targets = self.policy.step(t, self.measure(), command, epsilon)
            trunk_touch = False
            for s in range(S):
                q, qd = d.qpos[self.qpos_adr], d.qvel[self.qvel_adr]
                d.ctrl[self.act] = np.clip(c.kp * (targets - q) - c.kd * qd, -c.torque_limits, c.torque_limits)
                mujoco.mj_step(m, d)
                sd = d.sensordata
                cs = sd[ix.contact]
                contact[0, s], force[0, s] = cs[:, 0] > 0, np.linalg.norm(cs[:, 1:], axis=1)
                normal_force[0, s] = np.abs(cs[:, 3])  # flat ground: the normal is z
                foot_vel[0, s], foot_pos[0, s] = sd[ix.foot_vel], sd[ix.foot_pos]
                trunk_touch |= bool(sd[touch] > 0)
            events = cost_mod.foot_events(contact, foot_vel, normal_force, prev_contact, prev_vel, self.mass)
            step_cost = float(cost_mod.step_cost(self.cost_cfg, events, contact, force, m.opt.timestep,
                                                 np.hypot([vx], [vy]))[0][0])
            prev_contact, prev_vel = contact[:, -1].copy(), foot_vel[:, -1].copy()
            base = np.broadcast_to(d.qpos[0:3], (1, S, 3))
            step_log = {key: value[0].copy() for key, value in synth.step_log_arrays(events, foot_pos, base).items()}
            for key, value in step_log.items():
                log[key].append(value)
            mic.hear(t, m.opt.timestep, step_log)
            level = mic.level_db(t + c.control_dt)
            meas = self.measure()
            tilt = float(np.arccos(np.clip(-meas.projected_gravity[2], -1.0, 1.0)))
            tracking = float(np.hypot(vx - meas.base_lin_vel[0], vy - meas.base_lin_vel[1]))
            rows.append((t + c.control_dt, np.nan if epsilon is None else epsilon, vx, vy,
                         live.yaw_rate, *meas.base_lin_vel[:2], meas.base_ang_vel[2], float(d.qpos[2]), tilt,
                         *force[0].max(axis=0), *events.normal_speed[0].max(axis=0), step_cost, tracking,
                         np.nan if level is None else level, target, live.vx, unreachable))
            if on_step is not None:
                on_step(t + c.control_dt)
            if tilt > cfg.max_tilt or trunk_touch:
                fell = True
                break
        contact_log = synth.ContactLog(m.opt.timestep, **{k: np.concatenate(v) for k, v in log.items()})
        return Sim2SimResult(rows, fell, self._summary(rows, fell, contact_log),
                             [] if governor is None else governor.events)

    def _summary(self, rows, fell: bool, log: synth.ContactLog) -> dict[str, float]:
        """Means over the run (tracking and speed after settle_s); the noise over the settled part."""
        a = np.array(rows)
        col = {n: i for i, n in enumerate(CSV_COLUMNS)}
        after = a[:, col["t"]] > self.cfg.settle_s
        settled = a[after] if len(a) else a
        mean = (lambda name: float(settled[:, col[name]].mean())) if len(settled) else (lambda name: float("nan"))
        start = int(round(self.cfg.settle_s / log.dt)) if after.any() else 0
        quiet = synth.ContactLog(log.dt, *(getattr(log, k)[start:] for k in synth.LOG_FIELDS))
        mean_cost = float(settled[:, col["cost"]].mean()) if len(settled) else float("nan")
        touchdown_speed, cadence = quiet.touchdown_stats()
        forces = a[:, [col[f"force_{f}"] for f in FEET]]
        return {"duration_s": float(a[-1, col["t"]]), "fell": float(fell),
                "cost": float(self.cost_cfg.normalized(mean_cost)), "cost_db": float(self.cost_cfg.db_re_ref(mean_cost)),
                "db_a": synth.db_proxy(quiet, self.cfg.surface), "touchdown_speed": touchdown_speed,
                "cadence": cadence,
                "peak_force": float(forces.max()), "tracking_error": mean("tracking_error"), "vx": mean("vx"),
                "base_height": mean("base_height")}


def run_sim2sim(policy: ExportedPolicy, cfg: Sim2SimConfig, viewer: bool = False) -> Sim2SimResult:
    """Run headless, or in the MuJoCo viewer in real time with keys: up/down vx +-0.1 m/s,
    left/right yaw rate +-0.2 rad/s, ] / [ epsilon +-0.1 (clamped to the policy's range)."""
    sim = Sim2Sim(policy, cfg)
    live = sim.live_command()
    if not viewer:
        return sim.run(live)
    import mujoco.viewer

    c = policy.contract
    steps = {265: ("vx", 0.1), 264: ("vx", -0.1), 263: ("yaw_rate", 0.2), 262: ("yaw_rate", -0.2),
             93: ("epsilon", 0.1), 91: ("epsilon", -0.1)}

    def on_key(keycode: int) -> None:
        if keycode not in steps:
            return
        name, delta = steps[keycode]
        if name == "epsilon":
            live.epsilon = c.clamp_epsilon((live.epsilon or 0.0) + delta)
        else:
            setattr(live, name, getattr(live, name) + delta)
        print(f"vx {live.vx:.2f} m/s, yaw rate {live.yaw_rate:.2f} rad/s, epsilon {live.epsilon}", flush=True)

    with mujoco.viewer.launch_passive(sim.model, sim.data, key_callback=on_key) as view:
        start = time.perf_counter()

        def sync(t: float) -> None:
            view.sync()
            time.sleep(max(0.0, t - (time.perf_counter() - start)))

        return sim.run(live, sync)


def transfer_table(policy: ExportedPolicy, epsilons=(0.0, 0.5, 1.0), vx: float = 1.0, duration_s: float = 20.0,
                   physics_dt: float = 0.002, settle_s: float = 2.0) -> list[dict]:
    """Tracking error and noise cost per epsilon on the training model (scene_mjx at the training
    physics step) and on the full model at `physics_dt`: one row per (model, epsilon). A policy
    without an epsilon input runs once per model (epsilon None)."""
    if policy.contract.epsilon_range is None:
        epsilons = (None,)
    out = []
    for scene, dt in (("mjx", go2.SimConfig().timestep_s), ("full", physics_dt)):
        for eps in epsilons:
            cfg = Sim2SimConfig(scene=scene, physics_dt=dt, duration_s=duration_s, settle_s=settle_s, vx=vx,
                                epsilon=eps)
            result = Sim2Sim(policy, cfg).run()
            out.append({"model": f"{go2.SCENES[scene]}.xml, dt {dt:g} s", "epsilon": eps, **result.summary})
    return out


def markdown_table(rows: list[dict]) -> str:
    lines = ["| model | epsilon | tracking error (m/s) | mean vx (m/s) | normalized cost | level (dB re E_ref) "
             "| mic dB(A) | touchdown speed (m/s) | cadence (steps/s) | peak force (N) | fell |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        eps = "-" if r["epsilon"] is None else f"{r['epsilon']:g}"
        lines.append(f"| {r['model']} | {eps} | {r['tracking_error']:.3f} | {r['vx']:.3f} | {r['cost']:.3f} | "
                     f"{r['cost_db']:.1f} | {r['db_a']:.1f} | {r['touchdown_speed']:.2f} | {r['cadence']:.1f} | "
                     f"{r['peak_force']:.0f} | {'yes' if r['fell'] else 'no'} |")
    return "\n".join(lines) + "\n"
