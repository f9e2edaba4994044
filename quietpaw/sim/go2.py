"""The Unitree Go2 model of the paper's set-up (Sec. IV-A hardware): loading and MjSpec edits.

Loads `unitree_go2` from MuJoCo Menagerie (through `mujoco-menagerie`) and edits it into
the robot QuietPaw trains and evaluates:

- joint-space PD position actuators, Kp = 25 N m/rad, Kd = 0.6 N m s/rad (the paper's
  hardware gains), the real motors' torque limits (`robots.go2.TORQUE_LIMITS`), one actuator
  per joint in action order (`robots.go2.JOINT_NAMES`);
- physics step 0.005 s;
- a foot site per calf (the full model lacks them) and per foot: a `contact` sensor
  (contact found + net force), a `framelinvel` and a `framepos` sensor on the foot site;
- the chosen terrain.

The robot's own facts (joint and foot order, limits, default pose) are `quietpaw.robots.go2`;
this module maps the model to them by name.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from quietpaw.config import ConfigError
from quietpaw.robots.go2 import FEET, JOINT_NAMES, KD_RANGE, KP_RANGE, TORQUE_LIMITS, joint_part
from quietpaw.sim import terrain as terrain_mod
from quietpaw.validate import in_range, one_of, positive_int

SCENES = {"mjx": "scene_mjx", "full": "scene"}
CONES = ("scene", "elliptic")  # SimConfig.cone: the scene's own friction cone, or elliptic everywhere
# Solver iterations (iterations, ls_iterations) per scene; 0 keeps the file's own. On
# scene_mjx the file's single iteration gives contact-force spikes of thousands of newtons
# at impacts; 3 / 5 brings the top-10 % contact forces within 20 % of the full model for
# 16 % less speed (benchmarks/fidelity.py, docs/benchmarks.md).
SCENE_SOLVER = {"mjx": (3, 5), "full": (0, 0)}
# Solver iterations (iterations, ls_iterations) at least for an environment switched to the elliptic
# friction cone (`MujocoBatchEngine.randomize`). Unconverged elliptic contacts give force spikes that
# the squared force excess of the acoustic cost magnifies: a fine-tuning at 10 / 10 had iterations
# whose mean per-step cost jumped from 0.05 to 40-2,260. Under random actions (std 0.5, 128
# environments x 200 steps) the largest per-step cost is 35 at 10 / 10 and 1.5 at 30 / 30, as at
# 100 / 50 (pyramidal 3 / 5: 2.8, scene.xml: 1.1). Elliptic steps cost about 2x pyramidal ones.
ELLIPTIC_SOLVER = (30, 30)
# Bodies whose contact with anything ends an episode (a fall or a kneel).
TOUCH_BODIES = ("base",) + tuple(f"{leg}_{part}" for leg in FEET for part in ("hip", "thigh"))
# Foot sphere centre relative to the calf body (m), as in both Menagerie models.
FOOT_OFFSET = (-0.002, 0.0, -0.213)


@dataclass
class SimConfig:
    """Physics and actuation.

    scene: "mjx" (scene_mjx.xml: sphere collisions, pyramidal cone, training default) or
        "full" (scene.xml: mesh-shaped primitives, elliptic cone, higher fidelity).
    timestep_s: physics step (s).
    decimation: physics steps per policy step (policy rate = 1 / (timestep_s * decimation)).
    kp: PD stiffness (N m / rad). kd: PD damping (N m s / rad).
    solver_iterations / ls_iterations: constraint solver iterations; 0 takes the scene's
        QuietPaw default (`SCENE_SOLVER`).
    cone: "scene" (the scene file's friction cone: pyramidal on scene_mjx, elliptic on scene.xml)
        or "elliptic" (every contact on the elliptic cone, with at least `ELLIPTIC_SOLVER`
        iterations: scene_mjx with the full model's cone, what the training probe checks the knob on).
    """

    scene: str = "mjx"
    timestep_s: float = 0.005
    decimation: int = 4
    kp: float = 25.0
    kd: float = 0.6
    solver_iterations: int = 0
    ls_iterations: int = 0
    cone: str = "scene"

    def __post_init__(self) -> None:
        one_of("sim.cone", self.cone, CONES)
        one_of("sim.scene", self.scene, SCENES)
        in_range("sim.timestep_s", self.timestep_s, 0.0, 0.02, "a physics step in (0, 0.02] s", open_lo=True)
        positive_int("sim.decimation", self.decimation)
        bounds = "(the Go2 bounds a deploy holds a policy to, docs/deployment.md)"
        in_range("sim.kp", self.kp, *KP_RANGE, f"a gain in [{KP_RANGE[0]:g}, {KP_RANGE[1]:g}] {bounds}", unit="N m/rad")
        in_range("sim.kd", self.kd, *KD_RANGE, f"a gain in [{KD_RANGE[0]:g}, {KD_RANGE[1]:g}] {bounds}",
                 unit="N m s/rad")


def load_spec(scene: str) -> mujoco.MjSpec:
    """The unedited Menagerie Go2 scene as an MjSpec ("mjx" or "full")."""
    import mujoco_menagerie

    if scene not in SCENES:
        raise ConfigError(f"unknown scene {scene!r}; expected one of {list(SCENES)}")
    try:
        return mujoco_menagerie.get("unitree_go2").spec(SCENES[scene])
    except mujoco_menagerie.MenagerieError as exc:  # offline: the first use downloads the model
        raise ConfigError(f"the Go2 model (mujoco-menagerie unitree_go2) is not available: {exc}; on a machine "
                          f"without internet access set MENAGERIE_ROOT to a local copy of mujoco_menagerie "
                          f"(see README, Set-up)") from None


def build_spec(sim: SimConfig, terrain: str = "flat",
               rough: terrain_mod.TerrainConfig | None = None) -> mujoco.MjSpec:
    """The edited Go2 scene: PD actuators, foot sensors, timestep, terrain."""
    spec = load_spec(sim.scene)
    spec.option.timestep = sim.timestep_s
    iterations = sim.solver_iterations or SCENE_SOLVER[sim.scene][0]
    ls_iterations = sim.ls_iterations or SCENE_SOLVER[sim.scene][1]
    if sim.cone == "elliptic":
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        iterations = max(iterations or spec.option.iterations, ELLIPTIC_SOLVER[0])
        ls_iterations = max(ls_iterations or spec.option.ls_iterations, ELLIPTIC_SOLVER[1])
    if iterations:
        spec.option.iterations = iterations
    if ls_iterations:
        spec.option.ls_iterations = ls_iterations

    for act in list(spec.actuators):
        spec.delete(act)
    # The scene's own sensors (joint, IMU) are not used: state is read from qpos/qvel.
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    for name in JOINT_NAMES:
        part = joint_part(name)
        joint = spec.joint(name)
        lo, hi = joint.range
        act = spec.add_actuator(name=name.removesuffix("_joint"), target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=sim.kp, kv=sim.kd)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo, hi]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-TORQUE_LIMITS[part], TORQUE_LIMITS[part]]

    for leg in FEET:
        site_name = f"{leg}_foot"
        if spec.site(site_name) is None:
            spec.body(f"{leg}_calf").add_site(name=site_name, pos=list(FOOT_OFFSET))
        spec.add_sensor(
            name=f"{leg}_contact",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=leg,
            # data = found | force, reduce = net force, one slot
            intprm=[1 | 2, 3, 1],
        )
        spec.add_sensor(name=f"{leg}_vel", type=mujoco.mjtSensor.mjSENS_FRAMELINVEL,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site_name)
        spec.add_sensor(name=f"{leg}_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site_name)

    # Trunk, hip and thigh contacts end an episode: one `found` contact sensor per body.
    for body in TOUCH_BODIES:
        spec.add_sensor(
            name=f"{body}_touch",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=body,
            intprm=[1, 0, 1],
        )

    terrain_mod.apply(spec, terrain, rough or terrain_mod.TerrainConfig())
    return spec


def torque_motor_model(scene: str, timestep_s: float) -> mujoco.MjModel:
    """The Go2 of `build_spec` (flat ground) with direct torque motors instead of PD actuators.

    For loops that compute the PD torque themselves, as the real motor drivers do (sim-to-sim,
    the simulated DDS robot): each actuator keeps its name and joint, ctrl becomes the joint
    torque (N m), limited to the motor's torque range.
    """
    spec = build_spec(SimConfig(scene=scene, timestep_s=timestep_s))
    for act in spec.actuators:
        lo, hi = act.forcerange
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo, hi]
    return spec.compile()


@dataclass(frozen=True)
class ModelIndex:
    """Addresses in a compiled model, found by name (never by position)."""

    joint_qpos: np.ndarray  # (NUM_JOINTS,) qpos address of each joint, `JOINT_NAMES` order
    joint_qvel: np.ndarray  # (NUM_JOINTS,) qvel address of each joint
    actuator: np.ndarray  # (NUM_JOINTS,) actuator id driving each joint
    contact: np.ndarray  # (NUM_FEET, 4) sensordata slice per foot: found, fx, fy, fz
    foot_vel: np.ndarray  # (NUM_FEET, 3) sensordata addresses of each foot's world velocity
    foot_pos: np.ndarray  # (NUM_FEET, 3) sensordata addresses of each foot's world position
    foot_geom: np.ndarray  # (NUM_FEET,) foot geom ids
    touch: np.ndarray  # (len(TOUCH_BODIES),) sensordata address of each body's contact `found`
    base_body: int
    floor_geom: int
    mass: float  # total mass (kg)

    def joints(self, names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(qpos addresses, qvel addresses, actuator ids) of the joints `names`, in that order."""
        order = [JOINT_NAMES.index(n) for n in names]
        return self.joint_qpos[order], self.joint_qvel[order], self.actuator[order]

    @staticmethod
    def of(model: mujoco.MjModel) -> ModelIndex:
        def sensor_adr(name: str, dim: int) -> np.ndarray:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
            if sid < 0:
                raise ValueError(f"model has no sensor {name!r}")
            adr = model.sensor_adr[sid]
            return np.arange(adr, adr + dim)

        def obj_id(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise ValueError(f"model has no {kind.name.removeprefix('mjOBJ_').lower()} {name!r}")
            return i

        joints = [obj_id(mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
        acts = [obj_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n.removesuffix("_joint")) for n in JOINT_NAMES]
        feet = [obj_id(mujoco.mjtObj.mjOBJ_GEOM, leg) for leg in FEET]
        floor = obj_id(mujoco.mjtObj.mjOBJ_GEOM, "floor")
        base = obj_id(mujoco.mjtObj.mjOBJ_BODY, "base")
        return ModelIndex(
            joint_qpos=model.jnt_qposadr[joints].copy(),
            joint_qvel=model.jnt_dofadr[joints].copy(),
            actuator=np.array(acts),
            contact=np.stack([sensor_adr(f"{leg}_contact", 4) for leg in FEET]),
            foot_vel=np.stack([sensor_adr(f"{leg}_vel", 3) for leg in FEET]),
            foot_pos=np.stack([sensor_adr(f"{leg}_pos", 3) for leg in FEET]),
            foot_geom=np.array(feet),
            touch=np.concatenate([sensor_adr(f"{b}_touch", 1) for b in TOUCH_BODIES]),
            base_body=base,
            floor_geom=floor,
            mass=float(model.body_mass.sum()),
        )
