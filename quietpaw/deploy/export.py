"""Policy export of the paper's deployment (Sec. IV-D; SPEC Sec. 5): a checkpoint as `policy.onnx`
(normalization, epsilon conditioning and action clipping inside the graph) plus `policy.json`
(everything a deploy program needs; the contract of `quietpaw.deploy.contract`).

The graph takes `obs` = [actor observation (raw SI, `env.obs_layout`), epsilon copies] as float32
[batch, obs_dim] and returns `actions` float32 [batch, NUM_JOINTS]: the deterministic actor output
clipped to +- clip_actions. The epsilon copies (1, or 10 for R&C) enter the actor as given, so
an R&C client must repeat epsilon itself, as in training.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from quietpaw.config import atomic_write_bytes, save_json, to_dict
from quietpaw.deploy.contract import (FORMAT, JSON_FILE, ONNX_FILE, ContractError, load_exported,
                                     validate_metadata)
from quietpaw.policy.load import RUN_CHECKPOINTS, LoadedPolicy, load_policy, run_checkpoint
from quietpaw.outputs import Output, check_outputs
from quietpaw.robots.go2 import DEFAULT_JOINT_POS, JOINT_NAMES, NUM_JOINTS, joint_limits, torque_limits
from quietpaw.sim.go2 import load_spec
from quietpaw.task import gait
from quietpaw.task.commands import COMMAND_NAMES, PHASE, OFFSET, BOUND, FREQ
from quietpaw.task.config import EnvConfig

EXPORT_TOLERANCE = 1e-4  # max |onnxruntime - torch| accepted by the post-export check


class ExportGraph(nn.Module):
    """obs [B, num_obs + copies] -> clipped deterministic actions [B, NUM_JOINTS]."""

    def __init__(self, policy: LoadedPolicy) -> None:
        super().__init__()
        self.normalizer = policy.normalizer
        self.actor = policy.actor
        self.num_obs = policy.num_obs
        self.clip = float(policy.config.env.clip_actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = torch.cat([self.normalizer(obs[:, :self.num_obs]), obs[:, self.num_obs:]], dim=1)
        return self.actor(x).clamp(-self.clip, self.clip)


@dataclass(frozen=True)
class ExportResult:
    onnx_path: Path
    json_path: Path
    max_abs_error: float  # onnxruntime vs torch on random observations


def resolve_checkpoint(run: str | os.PathLike, checkpoint: str = "best") -> Path:
    """The checkpoint file: RUN/best.pt, RUN/last.pt (a shipped policy directory's policy.pt), or
    the path `checkpoint` (as given, or inside RUN)."""
    run = Path(run)
    if checkpoint in RUN_CHECKPOINTS:
        path = run_checkpoint(run, checkpoint)
    else:
        path = Path(checkpoint)
        if not path.is_file() and (run / checkpoint).is_file():
            path = run / checkpoint
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist (--checkpoint: 'best', 'last' or a .pt file)")
    return path


def env_contract(env: EnvConfig) -> dict:
    """The fields of policy.json that the training environment `env` fixes, as written there: the
    joints and their pose, the action mapping, the PD gains, the control period and the command
    defaults. `policy_metadata` writes them; `quietpaw play` checks an export against them."""
    return {
        "joint_names": list(JOINT_NAMES),
        "default_joint_pos": DEFAULT_JOINT_POS.tolist(),
        "action_scale": env.joint_action_scale.tolist(),
        "action_clip": float(env.clip_actions),
        "kp": [float(env.sim.kp)] * NUM_JOINTS,
        "kd": [float(env.sim.kd)] * NUM_JOINTS,
        "control_dt": float(env.policy_dt),
        "history_length": 1,
        "command_defaults": env.command_defaults.tolist(),
    }


def policy_metadata(policy: LoadedPolicy) -> dict:
    """policy.json for `policy` (see the schema in quietpaw/deploy/schema/policy.schema.json)."""
    env = policy.config.env
    fixed = env_contract(env)
    copies = policy.conditioning.actor_copies
    defaults = np.array(fixed["command_defaults"])
    offsets = gait.foot_offsets(defaults[None, PHASE], defaults[None, OFFSET], defaults[None, BOUND])[0]
    spec = load_spec(env.sim.scene)
    trained = np.array([spec.joint(n).range for n in JOINT_NAMES])
    robot = joint_limits()  # never wider than the robot's (scene_mjx lets the rear thighs swing further)
    limits = np.stack([np.maximum(trained[:, 0], robot[:, 0]), np.minimum(trained[:, 1], robot[:, 1])], axis=1)
    observation = [{"name": n, "size": s} for n, s in policy.obs_layout]
    if copies:
        observation.append({"name": "epsilon", "size": copies})
    return {
        "format": FORMAT,
        "method": policy.method.name,
        "joint_names": fixed["joint_names"],
        "default_joint_pos": fixed["default_joint_pos"],
        "action_scale": fixed["action_scale"],
        "action_clip": fixed["action_clip"],
        "kp": fixed["kp"],
        "kd": fixed["kd"],
        "torque_limits": torque_limits().tolist(),
        "joint_limits": limits.tolist(),
        "control_dt": fixed["control_dt"],
        "observation": observation,
        "history_length": fixed["history_length"],
        "command_names": list(COMMAND_NAMES),
        "command_defaults": fixed["command_defaults"],
        "gait": {"frequency_hz": float(defaults[FREQ]), "foot_phase_offsets": offsets.tolist()},
        "epsilon_range": [0.0, 1.0] if copies else None,
        "noise_cost": to_dict(env.cost),
        "source": {"checkpoint": policy.path.name, "iteration": policy.iteration},
    }


def random_observations(policy: LoadedPolicy, n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """`n` raw observations spread like the training data (normalizer mean +- 2 std) and
    epsilons in [0, 1]: (obs [n, num_obs], eps [n, 1])."""
    g = torch.Generator().manual_seed(seed)
    norm = policy.normalizer
    obs = norm.mean + norm.var.sqrt() * 2 * (torch.rand(n, policy.num_obs, generator=g) * 2 - 1)
    return obs.float(), torch.rand(n, 1, generator=g)


def export_policy(policy: LoadedPolicy, out_dir: str | os.PathLike, force: bool = False) -> ExportResult:
    """Write OUT/policy.onnx and OUT/policy.json, after checking them: both are written into a temporary
    directory next to OUT, reloaded there through the contract and compared with the torch policy
    (ContractError above EXPORT_TOLERANCE); only then do they replace OUT's files (policy.json last).
    A refused export leaves a previous one in OUT untouched; other files in OUT are kept. An export of
    another policy in OUT (`check_replaces`) is replaced only with `force`."""
    out_dir = Path(out_dir)
    check_outputs([Output("export directory", out_dir, directory=True, names=(ONNX_FILE, JSON_FILE))],
                  [("checkpoint", policy.path)])
    metadata = policy_metadata(policy)
    if not force:
        check_replaces(out_dir, metadata)
    graph = ExportGraph(policy).eval()
    for name, value in graph.state_dict().items():
        if value.is_floating_point() and not torch.isfinite(value).all():
            raise ContractError(f"checkpoint {policy.path} has non-finite values in {name}; refusing to export")
    validate_metadata(metadata, "generated metadata")
    copies = policy.conditioning.actor_copies
    obs, eps = random_observations(policy, 256)
    full = torch.cat([obs, eps.expand(-1, copies)], dim=1)
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        # the TorchScript exporter (dynamo=False) is chosen on purpose: it matches onnxruntime to ~1e-7
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(graph, (full[:1],), buffer, input_names=["obs"], output_names=["actions"],
                          dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}}, dynamo=False)
        expected = policy.act(obs, eps[:, 0]).clamp(-graph.clip, graph.clip).numpy()
    onnx_bytes = with_metadata(buffer.getvalue(), metadata)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out_dir.parent, prefix=f".{out_dir.name}.", suffix=".tmp"))
    try:
        atomic_write_bytes(staging / ONNX_FILE, onnx_bytes)
        save_json(staging / JSON_FILE, metadata)
        exported = load_exported(staging)
        error = float(np.abs(exported.act(full.numpy()) - expected).max())
        if error > EXPORT_TOLERANCE:
            raise ContractError(f"{out_dir / ONNX_FILE}: onnxruntime differs from the torch policy by {error:.3g} "
                                f"(> {EXPORT_TOLERANCE}); the export is not trustworthy and was not written")
        out_dir.mkdir(exist_ok=True)
        for name in (ONNX_FILE, JSON_FILE):
            os.replace(staging / name, out_dir / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return ExportResult(out_dir / ONNX_FILE, out_dir / JSON_FILE, error)


def check_replaces(out_dir: Path, metadata: dict) -> None:
    """ContractError if `out_dir` holds an export that is not of the same policy as `metadata` (the same
    method, checkpoint name and iteration), or files of one that cannot be read as such: another
    policy's export is replaced only with --force."""
    present = [name for name in (ONNX_FILE, JSON_FILE) if (out_dir / name).exists()]
    if not present:
        return
    new = f"{metadata['method']} ({metadata['source']['checkpoint']}, iteration {metadata['source']['iteration']})"
    try:
        old = json.loads((out_dir / JSON_FILE).read_text())
        same = all(old.get(k) == metadata[k] for k in ("method", "source"))
        held = f"{old['method']} ({old['source']['checkpoint']}, iteration {old['source']['iteration']})"
    except (OSError, ValueError, KeyError, TypeError):
        same, held = False, f"{', '.join(present)} of an unreadable export"
    if not same:
        raise ContractError(f"export directory {out_dir} holds the export of another policy, {held}; this one "
                            f"is {new}: use --force to replace it, or another --out")


def with_metadata(onnx_bytes: bytes, metadata: dict) -> bytes:
    """The ONNX model with every contract field in its metadata_props (key: the field, value: its
    JSON), so a lone policy.onnx describes itself, as Isaac Lab and mjlab exports do."""
    import onnx

    model = onnx.load_from_string(onnx_bytes)
    del model.metadata_props[:]
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, json.dumps(value)
    return model.SerializeToString()


def export_run(run: str | os.PathLike, out_dir: str | os.PathLike, checkpoint: str = "best",
               force: bool = False) -> ExportResult:
    """Export checkpoint `checkpoint` ('best', 'last' or a .pt path) of run directory `run`; `force`
    replaces another policy's export in `out_dir`."""
    path = resolve_checkpoint(run, checkpoint)
    check_outputs([Output("export directory", out_dir, directory=True, names=(ONNX_FILE, JSON_FILE))],
                  [("checkpoint", path)])  # before the checkpoint is loaded
    return export_policy(load_policy(path), out_dir, force)
