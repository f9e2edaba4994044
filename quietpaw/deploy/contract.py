"""The export contract of the deployed policy (paper Sec. IV-D; SPEC Sec. 5): reading and checking an
exported directory (`policy.onnx` + `policy.json`) and running it from measured robot state.

Every client (sim-to-sim, the Go2 bridge) goes through `load_exported`, which refuses, before
anything can move, a JSON of another format version, any non-finite number, joint names other than
the Go2's in the Go2's order, observation sizes that do not add up, motor-driving values the Go2
cannot take (`check_go2_bounds`: joint and torque limits wider than the robot's, a default pose
outside them, gains and control period outside `KP_MAX`, `KD_MAX`, `CONTROL_DT_RANGE`), ONNX
shapes that do not match the JSON, and a policy whose output is not finite on the nominal
standing observation. `ExportedPolicy.step` then builds the observation in
the contract's order (raw SI values; every scaling is inside the graph), runs the graph, checks
its output and returns joint targets `default + action_scale * action`.
"""

from __future__ import annotations

import json
import math
import os
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quietpaw.config import ConfigError
from quietpaw.robots import go2
from quietpaw.robots.go2 import JOINT_NAMES, NUM_FEET, NUM_JOINTS
from quietpaw.task.commands import CommandConfig

FORMAT = "quietpaw-policy/1"
SCHEMA_PATH = Path(__file__).with_name("schema") / "policy.schema.json"
ONNX_FILE, JSON_FILE = "policy.onnx", "policy.json"

# What the Go2 itself allows; policy.json may be stricter, never wider (SPEC Sec. 5, "joint and torque
# limits"): the joint limits and the action-scale bound are the robot's own (`go2.JOINT_LIMITS`,
# `go2.action_scale_fault`), which training holds to as well.
# Physical bounds on the gains and period a deploy may send (docs/deployment.md, "Bounds"). The paper's
# hardware gains are Kp 25 / Kd 0.6; Unitree's own Go2 standing example (unitree_mujoco
# example/python/stand_go2.py) uses Kp 50 / Kd 3.5. Kp 100 already saturates the 23.7 N m hip motor
# at a 0.24 rad tracking error, so more only stiffens the loop; Kd 5 N m s/rad brakes a joint moving at
# 5 rad/s with the hip's full torque.
KP_MAX = go2.KP_RANGE[1]  # N m / rad
KD_MAX = go2.KD_RANGE[1]  # N m s / rad
# Lower bounds: below Kp 5 N m/rad (a fifth of the trained 25) the legs cannot hold the trunk (the PD sag at
# standing exceeds 1 rad), and a kp of 1e-300 is a motor switched off; Kd below 0.1 N m s/rad (a sixth of the
# trained 0.6) leaves the joints undamped; a torque limit below a quarter of the motor's cannot stand the
# robot up (the calves need about 10 N m of their 45.43 at standing).
KP_MIN = go2.KP_RANGE[0]  # N m / rad
KD_MIN = go2.KD_RANGE[0]  # N m s / rad
TORQUE_MIN_FRACTION = 0.25
# 200 Hz to 20 Hz: the robot publishes its state at 500 Hz (one fresh state per tick needs >= 2 ms,
# a tick's inference and DDS round trip fit in 5 ms); below 20 Hz a 3 Hz trot gets fewer than four
# decisions per stance.
CONTROL_DT_RANGE = (0.005, 0.05)  # s
# Command values no policy was trained beyond: every command default must lie in its training range
# (CommandConfig defaults; the gait's phase, offset and bound are fractions of a cycle).
COMMAND_RANGES = {**{name: tuple(getattr(CommandConfig, name)) for name in ("vx", "vy", "yaw_rate", "gait_frequency",
                                                                          "stance_duration", "swing_height",
                                                                          "body_height")},
                  **{name: (0.0, 1.0) for name in ("gait_phase", "gait_offset", "gait_bound")}}
# Sizes of the fixed-size observation terms; `command` has len(command_names), `epsilon` 1 or 10.
TERM_SIZES = {"base_lin_vel": 3, "base_ang_vel": 3, "projected_gravity": 3, "joint_pos": NUM_JOINTS,
              "joint_vel": NUM_JOINTS, "last_action": NUM_JOINTS, "gait_clock": NUM_FEET}
EPSILON_SIZES = (1, 10)
VELOCITY_COMMANDS = ("vx", "vy", "yaw_rate")


class ContractError(ConfigError):
    """An exported policy breaks the contract; nothing may be sent to a robot."""


class PolicyOutputError(ContractError):
    """The policy produced a non-finite action."""


@dataclass(frozen=True)
class PolicyContract:
    """policy.json as typed values (arrays in action order; units in the schema)."""

    method: str
    joint_names: tuple[str, ...]
    default_joint_pos: np.ndarray  # (NUM_JOINTS,) rad
    action_scale: np.ndarray  # (NUM_JOINTS,) rad per unit action
    action_clip: float
    kp: np.ndarray  # (NUM_JOINTS,) N m / rad
    kd: np.ndarray  # (NUM_JOINTS,) N m s / rad
    torque_limits: np.ndarray  # (NUM_JOINTS,) N m
    joint_limits: np.ndarray  # (NUM_JOINTS, 2) rad
    control_dt: float  # s
    observation: tuple[tuple[str, int], ...]
    history_length: int
    command_names: tuple[str, ...]
    command_defaults: np.ndarray
    gait_frequency_hz: float
    foot_phase_offsets: np.ndarray  # (NUM_FEET,) FL, FR, RL, RR
    epsilon_range: tuple[float, float] | None
    noise_cost: dict

    @property
    def frame_dim(self) -> int:
        return sum(size for _, size in self.observation)

    @property
    def obs_dim(self) -> int:
        return self.history_length * self.frame_dim

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.observation)

    @property
    def epsilon_copies(self) -> int:
        return dict(self.observation).get("epsilon", 0)

    def check_epsilon(self, epsilon: float | None) -> float | None:
        """`epsilon` if the policy takes it and it lies in the range; the middle of the range for
        None; ContractError otherwise (bad input stops before the robot moves)."""
        if self.epsilon_range is None:
            if epsilon is not None:
                raise ContractError(f"epsilon = {epsilon}: this {self.method} policy has no epsilon input")
            return None
        lo, hi = self.epsilon_range
        if epsilon is None:
            return (lo + hi) / 2
        if not (isinstance(epsilon, (int, float)) and math.isfinite(epsilon) and lo <= epsilon <= hi):
            raise ContractError(f"epsilon = {epsilon!r}: expected a number in the policy's range [{lo}, {hi}]")
        return float(epsilon)

    def clamp_epsilon(self, epsilon: float) -> float | None:
        """A live epsilon change, clamped to the range (None for a policy without epsilon)."""
        if self.epsilon_range is None:
            return None
        return float(np.clip(epsilon, *self.epsilon_range))

    def command(self, vx: float = 0.0, vy: float = 0.0, yaw_rate: float = 0.0) -> np.ndarray:
        """The command vector: the defaults with the velocity command set."""
        cmd = self.command_defaults.copy()
        for name, value in zip(VELOCITY_COMMANDS, (vx, vy, yaw_rate)):
            cmd[self.command_names.index(name)] = value
        return cmd

    def order_of(self, names) -> np.ndarray:
        """For each name in `names` (another joint ordering), its index in the action order."""
        missing = [n for n in names if n not in self.joint_names]
        if missing:
            raise ContractError(f"joint(s) {missing} are not among the policy's joint_names {list(self.joint_names)}")
        return np.array([self.joint_names.index(n) for n in names])


def _schema_errors(data: dict) -> list[str]:
    try:
        import jsonschema
    except ImportError as exc:
        raise ContractError("checking policy.json needs the jsonschema package (pip install jsonschema)") from exc
    schema = json.loads(SCHEMA_PATH.read_text())
    validator = jsonschema.Draft202012Validator(schema)
    return [f"{'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message}"
            for e in sorted(validator.iter_errors(data), key=lambda e: list(map(str, e.absolute_path)))]


def validate_metadata(data: dict, source: str = "policy.json") -> PolicyContract:
    """Check `data` (the parsed policy.json) against the contract; the typed contract, or
    ContractError naming the bad value and what was expected."""
    if not isinstance(data, dict):
        raise ContractError(f"{source}: expected a JSON object, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        raise ContractError(f"{source}: format {data.get('format')!r} is not supported; expected {FORMAT!r}")
    bad = next(_non_finite(data), None)
    if bad is not None:
        raise ContractError(f"{source}: {bad[0]} = {bad[1]}: expected a finite number")
    names = data.get("joint_names")
    if isinstance(names, list):
        missing = [n for n in JOINT_NAMES if n not in names]
        unknown = [n for n in names if n not in JOINT_NAMES]
        if missing or unknown:
            raise ContractError(f"{source}: joint_names lacks {missing} and has unknown {unknown}; expected the "
                                f"{NUM_JOINTS} Go2 joints {list(JOINT_NAMES)} in action order")
    errors = _schema_errors(data)
    if errors:
        raise ContractError(f"{source} does not match the schema: " + "; ".join(errors[:5]))

    commands = tuple(data["command_names"])
    if len(data["command_defaults"]) != len(commands):
        raise ContractError(f"{source}: {len(data['command_defaults'])} command_defaults for {len(commands)} "
                            f"command_names")
    absent = [n for n in VELOCITY_COMMANDS if n not in commands]
    if absent:
        raise ContractError(f"{source}: command_names lacks {absent}; expected {list(VELOCITY_COMMANDS)} among them")
    sizes = {**TERM_SIZES, "command": len(commands)}
    seen = set()
    for term in data["observation"]:
        name, size = term["name"], term["size"]
        if name in seen:
            raise ContractError(f"{source}: observation term {name!r} appears twice")
        seen.add(name)
        expected = EPSILON_SIZES if name == "epsilon" else (sizes[name],)
        if size not in expected:
            raise ContractError(f"{source}: observation term {name!r} has size {size}; expected "
                                f"{' or '.join(map(str, expected))}")
    eps_range = data["epsilon_range"]
    if ("epsilon" in seen) != (eps_range is not None):
        raise ContractError(f"{source}: epsilon_range {eps_range!r} does not match the observation "
                            f"({'with' if 'epsilon' in seen else 'without'} an epsilon term)")
    if eps_range is not None and eps_range[0] > eps_range[1]:
        raise ContractError(f"{source}: epsilon_range {eps_range}: low exceeds high")
    limits = np.array(data["joint_limits"], dtype=np.float64)
    default = np.array(data["default_joint_pos"], dtype=np.float64)
    if not (limits[:, 0] < limits[:, 1]).all():
        raise ContractError(f"{source}: joint_limits {limits.tolist()}: expected lower < upper for every joint")
    gait = data["gait"]
    contract = PolicyContract(
        method=data["method"], joint_names=tuple(names), default_joint_pos=default,
        action_scale=np.array(data["action_scale"], dtype=np.float64), action_clip=float(data["action_clip"]),
        kp=np.array(data["kp"], dtype=np.float64), kd=np.array(data["kd"], dtype=np.float64),
        torque_limits=np.array(data["torque_limits"], dtype=np.float64), joint_limits=limits,
        control_dt=float(data["control_dt"]),
        observation=tuple((t["name"], int(t["size"])) for t in data["observation"]),
        history_length=int(data["history_length"]), command_names=commands,
        command_defaults=np.array(data["command_defaults"], dtype=np.float64),
        gait_frequency_hz=float(gait["frequency_hz"]),
        foot_phase_offsets=np.array(gait["foot_phase_offsets"], dtype=np.float64),
        epsilon_range=None if eps_range is None else (float(eps_range[0]), float(eps_range[1])),
        noise_cost=dict(data["noise_cost"]),
    )
    check_go2_bounds(contract, source)
    return contract


def _non_finite(value, path: str = ""):
    """(path, value) of every NaN or infinite number in parsed JSON `value` (json reads NaN and Infinity)."""
    if isinstance(value, float) and not math.isfinite(value):
        yield path, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _non_finite(item, f"{path}/{key}" if path else str(key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _non_finite(item, f"{path}[{i}]")


def check_go2_bounds(c: PolicyContract, source: str = "policy") -> None:
    """ContractError unless every motor-driving value of `c` is one the Go2 can take: joint and torque
    limits within the robot's, the default pose inside them, every number finite, KP_MIN <= kp <= KP_MAX,
    KD_MIN <= kd <= KD_MAX, torque limits at least TORQUE_MIN_FRACTION of the motor's, action scales
    within a 1/go2.ACTION_REACH of the joint's range, control_dt in CONTROL_DT_RANGE, every command default in
    its training range (`COMMAND_RANGES`) and the gait clock at the gait frequency commanded. Called on
    every load and again by the Go2 bridge before DDS opens (SPEC Sec. 5, "safety first")."""
    if tuple(c.joint_names) != JOINT_NAMES:  # every array of the file and the graph's outputs are in this order
        raise ContractError(f"{source}: joint_names {list(c.joint_names)} are out of order; expected the Go2's "
                            f"action order {list(JOINT_NAMES)}")
    arrays = {"default_joint_pos": c.default_joint_pos, "action_scale": c.action_scale, "kp": c.kp, "kd": c.kd,
              "torque_limits": c.torque_limits, "joint_limits": c.joint_limits, "control_dt": c.control_dt,
              "action_clip": c.action_clip}
    for field_name, value in arrays.items():
        value = np.asarray(value, dtype=np.float64)
        if not np.isfinite(value).all():
            raise ContractError(f"{source}: {field_name} = {value.tolist()}: expected finite numbers")
    robot = go2.joint_limits()
    torque = go2.torque_limits()
    for i, name in enumerate(JOINT_NAMES):
        lo, hi = c.joint_limits[i]
        if lo < robot[i, 0] or hi > robot[i, 1]:
            raise ContractError(f"{source}: joint_limits of {name} [{lo:g}, {hi:g}] rad are wider than the Go2's "
                                f"[{robot[i, 0]:g}, {robot[i, 1]:g}] rad")
        if c.torque_limits[i] > torque[i]:
            raise ContractError(f"{source}: torque_limits of {name} {c.torque_limits[i]:g} N m exceeds the Go2's "
                                f"motor limit {torque[i]:g} N m")
        if not lo <= c.default_joint_pos[i] <= hi:
            raise ContractError(f"{source}: default_joint_pos of {name} {c.default_joint_pos[i]:g} rad lies outside "
                                f"its joint_limits [{lo:g}, {hi:g}] rad")
        if not KP_MIN <= c.kp[i] <= KP_MAX:
            raise ContractError(f"{source}: kp of {name} = {c.kp[i]:g} N m/rad: expected a gain in [{KP_MIN:g}, "
                                f"{KP_MAX:g}] N m/rad (the Go2 bounds of docs/deployment.md)")
        if not KD_MIN <= c.kd[i] <= KD_MAX:
            raise ContractError(f"{source}: kd of {name} = {c.kd[i]:g} N m s/rad: expected a gain in [{KD_MIN:g}, "
                                f"{KD_MAX:g}] N m s/rad (the Go2 bounds of docs/deployment.md)")
        if c.torque_limits[i] < TORQUE_MIN_FRACTION * torque[i]:
            raise ContractError(f"{source}: torque_limits of {name} {c.torque_limits[i]:g} N m: expected at least "
                                f"{TORQUE_MIN_FRACTION:g} of the motor's {torque[i]:g} N m")
    fault = go2.action_scale_fault(c.action_scale)
    if fault:
        raise ContractError(f"{source}: {fault}")
    for name, value in zip(c.command_names, c.command_defaults):
        lo, hi = COMMAND_RANGES.get(name, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise ContractError(f"{source}: command_defaults {name} = {value:g}: expected a value in its training "
                                f"range [{lo:g}, {hi:g}]")
    if "gait_frequency" in c.command_names:
        commanded = c.command_defaults[c.command_names.index("gait_frequency")]
        if c.gait_frequency_hz != commanded:
            raise ContractError(f"{source}: gait/frequency_hz = {c.gait_frequency_hz:g} Hz: expected the gait "
                                f"frequency the policy is commanded, command_defaults gait_frequency = {commanded:g} Hz")
    else:
        lo, hi = COMMAND_RANGES["gait_frequency"]
        if not lo <= c.gait_frequency_hz <= hi:
            raise ContractError(f"{source}: gait/frequency_hz = {c.gait_frequency_hz:g} Hz: expected a frequency in "
                                f"the training range [{lo:g}, {hi:g}] Hz")
    lo, hi = CONTROL_DT_RANGE
    if not lo <= c.control_dt <= hi:
        raise ContractError(f"{source}: control_dt = {c.control_dt:g} s: expected a period in [{lo:g}, {hi:g}] s "
                            f"(200 Hz to 20 Hz)")


def exported_paths(target: str | os.PathLike) -> tuple[Path, Path]:
    """(policy.onnx, policy.json) of an exported directory, or of a lone .onnx file and the
    policy.json beside it (which may not exist)."""
    target = Path(target)
    if target.is_file() and target.suffix == ".onnx":
        return target, target.parent / JSON_FILE
    return target / ONNX_FILE, target / JSON_FILE


def policy_reads(target: str | os.PathLike) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
    """What a command reading the exported policy `target` reads, for `quietpaw.outputs.check_outputs`:
    (input files, directories): a directory, or a lone .onnx file and the policy.json beside it."""
    onnx_path, json_path = exported_paths(target)
    if Path(target).is_dir():
        return [], [("policy directory", Path(target))]
    return [("policy", onnx_path), ("policy", json_path)], []


def onnx_contract(onnx_path: Path) -> dict | None:
    """The contract fields the export wrote into the ONNX file's metadata_props (each a JSON value),
    None for an ONNX file without them. Reads the model's metadata only (onnx, no session)."""
    import onnx

    try:
        model = onnx.load(str(onnx_path), load_external_data=False)
    except Exception as exc:  # onnx raises protobuf's DecodeError and others for a damaged file
        raise ContractError(f"{onnx_path} is not a readable ONNX model: {exc}") from None
    props = {p.key: p.value for p in model.metadata_props}
    if props.get("format") != json.dumps(FORMAT):
        return None
    try:
        return {k: json.loads(v) for k, v in props.items()}
    except json.JSONDecodeError as exc:
        raise ContractError(f"{onnx_path}: metadata is not valid JSON: {exc}") from None


def load_contract(target: str | os.PathLike) -> PolicyContract:
    """The checked contract of an exported policy: its policy.json, or (a lone .onnx, or a
    directory without policy.json) the contract inside the ONNX file's metadata. When both are
    there they must agree field by field: a policy.json edited after the export is refused."""
    onnx_path, path = exported_paths(target)
    embedded = onnx_contract(onnx_path) if onnx_path.is_file() else None
    if not path.is_file():
        if embedded is not None:
            return validate_metadata(embedded, f"{onnx_path} metadata")
        raise FileNotFoundError(f"{path} does not exist: expected an exported policy directory "
                                f"(quietpaw export RUN --out DIR) or a policy.onnx with its metadata")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ContractError(f"{path} is not valid JSON: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ContractError(f"{path} is not UTF-8 text (byte {exc.start}); expected the policy.json of an "
                            f"export") from None
    contract = validate_metadata(data, str(path))
    if embedded is not None:
        for key in sorted(set(data) | set(embedded)):
            if json.dumps(data.get(key), sort_keys=True) != json.dumps(embedded.get(key), sort_keys=True):
                raise ContractError(f"{path}: field {key!r} disagrees with the metadata of {onnx_path.name} "
                                    f"({_short(data.get(key))} against {_short(embedded.get(key))}); "
                                    "re-export, or remove the policy.json to use the ONNX file's own")
    return contract


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass
class Measured:
    """What the robot (or a simulator) measures, joints in the policy's action order.

    joint_pos (rad, absolute), joint_vel (rad/s), base_ang_vel (rad/s, body frame),
    projected_gravity (unit vector, body frame), base_lin_vel (m/s, body frame; only a
    simulator has it).
    """

    joint_pos: np.ndarray
    joint_vel: np.ndarray
    base_ang_vel: np.ndarray
    projected_gravity: np.ndarray
    base_lin_vel: np.ndarray | None = None


def projected_gravity(quat_wxyz: np.ndarray) -> np.ndarray:
    """The gravity direction (0, 0, -1) in the body frame of orientation `quat_wxyz`."""
    w, x, y, z = quat_wxyz
    return np.array([-2 * (x * z - w * y), -2 * (y * z + w * x), -(1 - 2 * (x * x + y * y))])


class ExportedPolicy:
    """policy.onnx under its contract: observations in, checked joint targets out."""

    def __init__(self, contract: PolicyContract, session, directory: Path) -> None:
        self.contract, self.session, self.directory = contract, session, directory
        self._history: deque[np.ndarray] = deque(maxlen=contract.history_length)
        self.last_action = np.zeros(NUM_JOINTS)

    def reset(self) -> None:
        """Start an episode: no history, last action zero."""
        self._history.clear()
        self.last_action = np.zeros(NUM_JOINTS)

    def gait_clock(self, t: float) -> np.ndarray:
        """sin(2 pi phase_i), phase_i = (t f + offset_i) mod 1, t the time since start (s)."""
        c = self.contract
        return np.sin(2 * np.pi * ((t * c.gait_frequency_hz + c.foot_phase_offsets) % 1.0))

    def observation(self, t: float, measured: Measured, command: np.ndarray, epsilon: float | None) -> np.ndarray:
        """The graph's input (1, obs_dim) float32: this frame appended to the history, oldest first."""
        c = self.contract
        values = {"base_ang_vel": measured.base_ang_vel, "projected_gravity": measured.projected_gravity,
                  "command": command, "joint_pos": measured.joint_pos - c.default_joint_pos,
                  "joint_vel": measured.joint_vel, "last_action": self.last_action, "gait_clock": self.gait_clock(t),
                  "base_lin_vel": measured.base_lin_vel}
        if c.epsilon_copies:
            values["epsilon"] = np.full(c.epsilon_copies, epsilon)
        parts = []
        for name, size in c.observation:
            v = values[name]
            if v is None:
                raise ContractError(f"observation term {name!r} is not measured here")
            v = np.asarray(v, dtype=np.float64).reshape(-1)
            if v.size != size:
                raise ContractError(f"observation term {name!r}: got {v.size} values, expected {size}")
            parts.append(v)
        frame = np.concatenate(parts)
        if not self._history:
            self._history.extend([frame] * c.history_length)
        else:
            self._history.append(frame)
        return np.concatenate(self._history)[None].astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (B, NUM_JOINTS) for observations (B, obs_dim); PolicyOutputError if any is not finite."""
        actions = self.session.run(["actions"], {"obs": np.asarray(obs, dtype=np.float32)})[0].astype(np.float64)
        if not np.isfinite(actions).all():
            raise PolicyOutputError(f"policy {self.directory} produced non-finite actions {actions.tolist()}")
        return actions

    def step(self, t: float, measured: Measured, command: np.ndarray, epsilon: float | None) -> np.ndarray:
        """One policy step: joint targets (NUM_JOINTS,) in action order, rad."""
        action = self.act(self.observation(t, measured, command, epsilon))[0]
        self.last_action = action
        return self.contract.default_joint_pos + self.contract.action_scale * action

    def nominal(self) -> Measured:
        """The standing robot at rest in the default pose."""
        zeros = np.zeros(3)
        return Measured(self.contract.default_joint_pos.copy(), np.zeros(NUM_JOINTS), zeros, np.array([0.0, 0.0, -1.0]),
                        zeros)


def _check_onnx_shapes(session, contract: PolicyContract, path: Path) -> None:
    inputs, outputs = session.get_inputs(), session.get_outputs()
    if [i.name for i in inputs] != ["obs"] or [o.name for o in outputs] != ["actions"]:
        raise ContractError(f"{path}: inputs {[i.name for i in inputs]} and outputs {[o.name for o in outputs]}; "
                            f"expected one input 'obs' and one output 'actions'")
    for tensor, width in ((inputs[0], contract.obs_dim), (outputs[0], NUM_JOINTS)):
        shape = tensor.shape
        if tensor.type != "tensor(float)" or len(shape) != 2 or shape[1] != width:
            raise ContractError(f"{path}: {tensor.name} is {tensor.type} {shape}; expected float32 [batch, {width}] "
                                f"(obs width from policy.json: {contract.history_length} x {contract.frame_dim})")


def load_exported(target: str | os.PathLike) -> ExportedPolicy:
    """Load and check an exported policy (a directory, or a lone policy.onnx carrying its
    contract); ContractError before anything can move."""
    import onnxruntime as ort

    path, _ = exported_paths(target)
    directory = path.parent
    contract = load_contract(target)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for unreadable models
        raise ContractError(f"{path} is not a loadable ONNX model: {exc}") from exc
    _check_onnx_shapes(session, contract, path)
    policy = ExportedPolicy(contract, session, directory)
    eps_values = [None] if contract.epsilon_range is None else sorted(set(contract.epsilon_range))
    for eps in eps_values:  # a dry run on the nominal standing observation
        policy.reset()
        policy.step(0.0, policy.nominal(), contract.command(), eps)
    policy.reset()
    return policy
