"""MuJoCo CPU engine for the paper's simulated set-up (Sec. IV-A): all environments in one
`mujoco.batch.Batch`, stepped on every core, per-substep foot sensors recorded.

One `Batch.rollout(decimation, control=..., record=("sensordata",))` call advances every
environment by one policy step with the joint targets given per substep (which is how
action latency is applied) and returns the foot contact, velocity and position sensors of
every substep. The state is read and written through live `bind` views.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import batch as mjb

from quietpaw.config import ConfigError
from quietpaw.robots.go2 import DEFAULT_JOINT_POS, JOINT_NAMES
from quietpaw.sim import go2, terrain as terrain_mod
from quietpaw.sim.engine import State, Substeps

# `Batch.warning` is (nsim, mjNWARNING, 2) of mjWarningStat {lastinfo, number}: the count is field 1.
# (lastinfo is e.g. the index of the bad qpos element, 0 for the first: it cannot tell a warning.)
WARNING_COUNT = 1
# Resident memory per environment of a Go2Env (MuJoCo data, recorded sensors, task arrays), measured:
# 1.18 MB at 512 environments (scene_mjx, flat; the fixed overhead of the process comes on top).
BYTES_PER_ENV = 1.2e6


def check_memory(num_envs: int) -> None:
    """ConfigError, before anything is allocated, if `num_envs` simulations cannot fit in the memory
    this machine has available (Linux MemAvailable; no check where it is unknown). Too many
    environments would otherwise end in std::bad_alloc or the kernel's out-of-memory kill."""
    try:
        with open("/proc/meminfo") as f:
            available = next(int(line.split()[1]) * 1024 for line in f if line.startswith("MemAvailable:"))
    except (OSError, StopIteration, ValueError):
        return
    needed = num_envs * BYTES_PER_ENV
    if needed > available:
        raise ConfigError(f"num_envs = {num_envs}: {num_envs} simulations need about {needed / 1e9:.3g} GB of "
                          f"memory and this machine has {available / 1e9:.3g} GB available; use at most "
                          f"{int(available // BYTES_PER_ENV)} environments")


class MujocoBatchEngine:
    """N Go2 simulations in one multi-threaded MuJoCo batch."""

    def __init__(self, sim: go2.SimConfig, num_envs: int, terrain: str = "flat",
                 rough: terrain_mod.TerrainConfig | None = None, num_threads: int | None = None):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        check_memory(num_envs)
        self.sim_cfg = sim
        rough = rough or terrain_mod.TerrainConfig()
        self.model = go2.build_spec(sim, terrain, rough).compile()
        self.index = go2.ModelIndex.of(self.model)
        self.num_envs = num_envs
        self.decimation = sim.decimation
        self.physics_dt = sim.timestep_s
        self.mass = self.index.mass
        self.nominal_friction = float(self.model.geom_friction[self.index.foot_geom[0], 0])
        self.joint_range = np.array([self.model.joint(n).range for n in JOINT_NAMES])
        self.heightmap = terrain_mod.HeightMap(terrain, rough)
        self.batch = mjb.Batch(self.model, num_envs, nthread=num_threads or 0, persistent=True)
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        ix = self.index
        self._jq, self._jv, self._act = ix.joint_qpos, ix.joint_qvel, ix.actuator
        self._control = np.zeros((num_envs, self.decimation, self.model.nu))
        self._targets = np.tile(DEFAULT_JOINT_POS, (num_envs, 1))
        self._record_out = None
        self._ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)
        # Nominal per-actuator PD parameters, scaled per environment by randomize().
        self._gain0 = self.model.actuator_gainprm[:, 0].copy()
        self._bias0 = self.model.actuator_biasprm[:, :3].copy()
        self._force0 = self.model.actuator_forcerange.copy()
        self.batch.reset(keyframe=-1)
        self._warnings = np.zeros(num_envs, dtype=np.int64)

    # -- state -------------------------------------------------------------------------
    def state(self) -> State:
        q, v = self._qpos, self._qvel
        return State(q[:, 0:3].copy(), q[:, 3:7].copy(), v[:, 0:3].copy(), v[:, 3:6].copy(),
                     q[:, self._jq], v[:, self._jv])

    def set_state(self, ids: np.ndarray, state: State) -> None:
        ids = np.asarray(ids)
        if ids.size == 0:
            return
        q = np.zeros((ids.size, self.model.nq))
        v = np.zeros((ids.size, self.model.nv))
        q[:, 0:3], q[:, 3:7], q[:, self._jq] = state.base_pos, state.base_quat, state.joint_pos
        v[:, 0:3], v[:, 3:6], v[:, self._jv] = state.base_lin_vel, state.base_ang_vel, state.joint_vel
        self.batch.reset(ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
        self._warnings[ids] = self.batch.warning[ids, :, WARNING_COUNT].sum(axis=1)
        self._qpos[ids] = q
        self._qvel[ids] = v
        self._targets[ids] = state.joint_pos
        self._ctrl[ids[:, None], self._act] = state.joint_pos
        self.batch.forward(ids)

    def push(self, ids: np.ndarray, delta_lin_vel: np.ndarray) -> None:
        self._qvel[ids, 0:3] += delta_lin_vel

    # -- stepping ----------------------------------------------------------------------
    def step(self, targets: np.ndarray, latency: np.ndarray | None = None) -> Substeps:
        if latency is not None and latency.any():
            # per-substep targets: the first latency[i] substeps keep the previous ones
            c = self._control
            late = np.arange(self.decimation)[None, :, None] < latency[:, None, None]  # (N, S, 1)
            c[:, :, self._act] = np.where(late, self._targets[:, None, :], targets[:, None, :])
            control = c
        else:
            self._ctrl[:, self._act] = targets
            control = None
        self._targets = np.array(targets, dtype=np.float64)
        out = self.batch.rollout(self.decimation, control=control, control_spec=self._ctrl_spec,
                                 record=("sensordata",), out=self._record_out)
        self._record_out = out
        sd = out["sensordata"]  # (N, S, nsensordata)
        ix = self.index
        cs = sd[:, :, ix.contact]  # (N, S, 4, 4): found, fx, fy, fz
        # MuJoCo resets a simulation whose state blows up and counts a warning: a rising
        # warning count, a failed call or a non-finite state all mean divergence.
        warnings = self.batch.warning[:, :, WARNING_COUNT].sum(axis=1)
        diverged = ((warnings > self._warnings) | (np.asarray(self.batch.status) != 0)
                    | ~np.isfinite(self._qpos).all(axis=1) | ~np.isfinite(self._qvel).all(axis=1))
        self._warnings = warnings
        foot_pos = sd[:, :, ix.foot_pos]
        force = cs[..., 1:]  # net contact force on the foot, world axes
        normal = None if self.heightmap.flat else self.heightmap.normal(foot_pos[..., :2])
        return Substeps(
            contact=cs[..., 0] > 0,
            contact_force=np.sqrt(np.einsum("nski,nski->nsk", force, force)),
            normal_force=np.abs(force[..., 2] if normal is None else np.einsum("nski,nski->nsk", force, normal)),
            ground_normal=normal,
            foot_vel=sd[:, :, ix.foot_vel],
            foot_pos=foot_pos,
            body_touch=(sd[:, :, ix.touch] > 0).any(axis=1),
            diverged=diverged,
        )

    def ground_height(self, xy: np.ndarray) -> np.ndarray:
        return self.heightmap(xy)

    # -- domain randomization ----------------------------------------------------------
    def randomize(self, ids: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Per-environment physics for environments `ids` (k,). Keys (each (k,) or (k, 3)):

        friction: sliding friction of the feet (they take precedence over the ground).
        restitution: in [0, 1), mapped to the feet's contact damping ratio 1 - restitution
            (MuJoCo contacts are soft; a lower damping ratio bounces more).
        payload: mass added to the trunk (kg).  gravity: (k, 3) gravity vector (m/s^2).
        motor_strength, kp_factor, kd_factor: multiply the PD torque, Kp and Kd.
        elliptic_cone: bool; True simulates the environment's contacts with the elliptic
            friction cone (with at least `go2.ELLIPTIC_SOLVER` solver iterations), False with
            the scene's own cone.
        """
        ids = np.asarray(ids)
        if ids.size == 0:
            return
        b, ix = self.batch, self.index
        need_const = False
        if "friction" in params:
            fr = b.expand("geom_friction")
            fr[ids[:, None], ix.foot_geom, 0] = params["friction"][:, None]
        if "restitution" in params:
            sr = b.expand("geom_solref")
            sr[ids[:, None], ix.foot_geom, 1] = np.clip(1.0 - params["restitution"], 0.05, 1.0)[:, None]
        if "payload" in params:
            mass = b.expand("body_mass")
            mass[ids, ix.base_body] = self.model.body_mass[ix.base_body] + params["payload"]
            need_const = True
        if "gravity" in params:
            b.expand("opt.gravity")[ids] = params["gravity"]
        if "elliptic_cone" in params:
            on = np.asarray(params["elliptic_cone"], dtype=bool)
            m = self.model.opt
            b.expand("opt.cone")[ids] = np.where(on, int(mujoco.mjtCone.mjCONE_ELLIPTIC), m.cone)
            b.expand("opt.iterations")[ids] = np.where(on, max(m.iterations, go2.ELLIPTIC_SOLVER[0]), m.iterations)
            b.expand("opt.ls_iterations")[ids] = np.where(on, max(m.ls_iterations, go2.ELLIPTIC_SOLVER[1]),
                                                          m.ls_iterations)
            need_const = True
        if {"motor_strength", "kp_factor", "kd_factor"} & params.keys():
            k = ids.size
            strength = params.get("motor_strength", np.ones(k))[:, None]
            kp = params.get("kp_factor", np.ones(k))[:, None] * strength
            kd = params.get("kd_factor", np.ones(k))[:, None] * strength
            b.expand("actuator_gainprm")[ids, :, 0] = self._gain0[None] * kp
            bias = b.expand("actuator_biasprm")
            bias[ids, :, 1] = self._bias0[None, :, 1] * kp
            bias[ids, :, 2] = self._bias0[None, :, 2] * kd
            b.expand("actuator_forcerange")[ids] = self._force0[None] * strength[:, :, None]
        if need_const:
            b.set_const(ids)

    def close(self) -> None:
        self.batch = None
