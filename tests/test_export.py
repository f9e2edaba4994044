"""Export (ONNX + policy.json) of real tiny checkpoints: onnxruntime reproduces torch, the JSON validates
against the schema, and the contract's observation rule reproduces the environment's observations."""

import dataclasses
import json

import jsonschema
import numpy as np
import onnxruntime as ort
import pytest
import torch

from quietpaw.cli import main
from quietpaw.deploy import export as export_mod
from quietpaw.deploy.contract import (SCHEMA_PATH, ContractError, ExportedPolicy, Measured,
                                     load_exported, projected_gravity)
from quietpaw.deploy.export import export_policy, export_run, random_observations
from quietpaw.policy.config import make_train_config
from quietpaw.policy.load import load_policy
from quietpaw.learn.runner import Runner
from quietpaw.robots import go2
from quietpaw.task.env import Go2Env

from tiny import train_kwargs


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One-iteration runs of a conditioned (cncp), a 10-copy (rc) and an unconditioned (ppo) method."""
    out = {}
    for method in ("cncp", "rc", "ppo"):
        run_dir = tmp_path_factory.mktemp("runs") / method
        cfg = make_train_config(method, iterations=1, **train_kwargs())
        Runner.create(cfg, run_dir).learn(progress=False)
        out[method] = run_dir
    return out


def onnx_actions(path, obs: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["actions"], {"obs": obs.astype(np.float32)})[0]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["cncp", "rc", "ppo"])
def test_onnx_reproduces_the_torch_policy_with_clipping_inside(runs, method, tmp_path):
    result = export_run(runs[method], tmp_path, checkpoint="last")
    policy = load_policy(runs[method] / "last.pt")
    copies = policy.conditioning.actor_copies
    obs, eps = random_observations(policy, 200, seed=1)
    obs[:20] *= 1e4  # far outside the data: actions beyond the clip
    full = torch.cat([obs, eps.expand(-1, copies)], dim=1).numpy()
    got = onnx_actions(result.onnx_path, full)
    torch_actions = policy.act(obs, eps[:, 0])
    clip = policy.config.env.clip_actions
    assert got.shape == (200, 12) and got.dtype == np.float32
    np.testing.assert_allclose(got, torch_actions.clamp(-clip, clip).numpy(), atol=1e-5, rtol=0)
    assert (torch_actions.abs() > clip).any(), "the extreme rows should exceed the clip"
    assert np.abs(got).max() <= clip


@pytest.mark.slow
def test_rc_graph_uses_the_ten_epsilon_copies_as_given(runs, tmp_path):
    export_run(runs["rc"], tmp_path)
    policy = load_policy(runs["rc"] / "best.pt")
    obs, _ = random_observations(policy, 8)
    same = torch.cat([obs, torch.full((8, 10), 0.5)], dim=1).numpy()
    mixed = same.copy()
    mixed[:, -10:-5] = 0.0  # half the copies say 0, half 0.5
    a_same, a_mixed = onnx_actions(tmp_path / "policy.onnx", same), onnx_actions(tmp_path / "policy.onnx", mixed)
    assert np.abs(a_same - a_mixed).max() > 1e-4
    np.testing.assert_allclose(a_same, policy.act(obs, 0.5).numpy(), atol=1e-5)


@pytest.mark.slow
def test_policy_json_validates_against_the_schema_and_states_the_training_setup(runs, tmp_path):
    export_run(runs["cncp"], tmp_path)
    meta = json.loads((tmp_path / "policy.json").read_text())
    jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text())).validate(meta)
    policy = load_policy(runs["cncp"] / "best.pt")
    assert meta["format"] == "quietpaw-policy/1"
    assert [(t["name"], t["size"]) for t in meta["observation"]] == policy.obs_layout + [("epsilon", 1)]
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"), providers=["CPUExecutionProvider"])
    assert session.get_inputs()[0].shape[1] == sum(t["size"] for t in meta["observation"]) == policy.num_obs + 1
    assert meta["joint_names"] == list(go2.JOINT_NAMES)
    assert meta["action_scale"][0::3] == [0.125] * 4 and meta["action_scale"][1::3] == [0.25] * 4
    assert meta["kp"] == [25.0] * 12 and meta["kd"] == [0.6] * 12 and meta["control_dt"] == pytest.approx(0.02)
    assert meta["gait"] == {"frequency_hz": 3.0, "foot_phase_offsets": [0.5, 0.0, 0.0, 0.5]}  # trot
    assert meta["epsilon_range"] == [0.0, 1.0] and meta["history_length"] == 1
    assert meta["noise_cost"]["f_max"] == policy.config.env.cost.f_max
    ppo_dir = tmp_path / "ppo"
    export_run(runs["ppo"], ppo_dir)
    ppo = json.loads((ppo_dir / "policy.json").read_text())
    assert ppo["epsilon_range"] is None and "epsilon" not in [t["name"] for t in ppo["observation"]]


@pytest.mark.slow
def test_contract_observation_reproduces_the_environment_observation(runs, tmp_path):
    """Built from measured state by the contract's rules (gait clock from time since start,
    command defaults, q - default, previous raw action), the observation equals the env's."""
    export_run(runs["cncp"], tmp_path)
    exported = load_exported(tmp_path)
    c = exported.contract
    cfg = load_policy(runs["cncp"] / "best.pt").config.env.evaluation()
    env = Go2Env(cfg, num_envs=1, seed=3, num_threads=1)
    env.fix_commands(0.7, 0.1, -0.2)
    obs, _ = env.reset()
    exported.reset()
    rng = np.random.default_rng(0)
    try:
        for k in range(30):
            st = env.engine.state()
            gravity = projected_gravity(st.base_quat[0])
            measured = Measured(st.joint_pos[0], st.joint_vel[0], st.base_ang_vel[0], gravity)
            built = exported.observation(k * c.control_dt, measured, c.command(0.7, 0.1, -0.2), 0.3)
            np.testing.assert_allclose(built[0, :-1], obs[0].numpy(), atol=1e-5)
            assert built[0, -1] == pytest.approx(0.3)
            action = rng.normal(0, 1, (1, 12))
            exported.last_action = action[0]
            obs = env.step(torch.from_numpy(action).float()).obs
    finally:
        env.close()


@pytest.mark.slow
def test_history_frames_are_stacked_oldest_first(runs, tmp_path):
    export_run(runs["cncp"], tmp_path)
    exported = load_exported(tmp_path)
    c = dataclasses.replace(exported.contract, history_length=2)
    stacked = ExportedPolicy(c, exported.session, tmp_path)
    nominal = stacked.nominal()
    first = stacked.observation(0.0, nominal, c.command(), 0.2)
    assert first.shape == (1, 2 * c.frame_dim)
    np.testing.assert_array_equal(first[0, :c.frame_dim], first[0, c.frame_dim:])  # padded with the first frame
    second = stacked.observation(0.1, nominal, c.command(), 0.9)
    np.testing.assert_array_equal(second[0, :c.frame_dim], first[0, c.frame_dim:])  # the older frame first
    assert second[0, -1] == pytest.approx(0.9) and second[0, c.frame_dim - 1] == pytest.approx(0.2)


@pytest.mark.slow
def test_export_refuses_non_finite_weights(runs, tmp_path):
    policy = load_policy(runs["cncp"] / "last.pt")
    with torch.no_grad():
        policy.actor.mean_net[0].weight[0, 0] = float("nan")
    with pytest.raises(ContractError, match="non-finite values in actor.mean_net.0.weight"):
        export_policy(policy, tmp_path)
    assert not (tmp_path / "policy.onnx").exists()


@pytest.mark.slow
def test_cli_export_writes_both_files_and_rejects_a_missing_checkpoint(runs, tmp_path, capsys):
    assert main(["export", str(runs["cncp"]), "--checkpoint", "last", "--out", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "policy.onnx").is_file() and (tmp_path / "x" / "policy.json").is_file()
    assert main(["export", str(runs["cncp"]), "--checkpoint", "nope.pt", "--out", str(tmp_path / "y")]) == 2
    assert "checkpoint nope.pt does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_a_refused_export_leaves_the_previous_export_intact(runs, tmp_path, monkeypatch):
    """Before, the files were written into OUT and checked there: a refused export had already replaced
    a good one. Now they are staged next to OUT and moved in only once verified; other files stay."""
    out = tmp_path / "exported"
    export_run(runs["cncp"], out, checkpoint="last")
    (out / "README.md").write_text("kept\n")
    before = {name: (out / name).read_bytes() for name in ("policy.onnx", "policy.json", "README.md")}
    monkeypatch.setattr(export_mod, "EXPORT_TOLERANCE", -1.0)  # every comparison now fails verification
    with pytest.raises(ContractError, match="not trustworthy and was not written"):
        export_run(runs["rc"], out, checkpoint="last", force=True)
    assert {name: (out / name).read_bytes() for name in before} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exported"]  # no staging directory left behind
    monkeypatch.undo()
    export_run(runs["rc"], out, checkpoint="last", force=True)  # a good export replaces it
    assert (out / "policy.json").read_bytes() != before["policy.json"] and (out / "README.md").read_text() == "kept\n"


@pytest.mark.slow
def test_export_never_writes_joint_limits_wider_than_the_robots(runs, tmp_path):
    """scene_mjx lets the rear thighs reach -1.5708 rad; the Go2 (and the full model) stops at -0.5236."""
    export_run(runs["ppo"], tmp_path)
    limits = np.array(json.loads((tmp_path / "policy.json").read_text())["joint_limits"])
    robot = go2.joint_limits()
    assert (limits[:, 0] >= robot[:, 0]).all() and (limits[:, 1] <= robot[:, 1]).all()
    assert limits[go2.JOINT_NAMES.index("RL_thigh_joint")].tolist() == [-0.5236, 3.4907]


@pytest.mark.slow
def test_cli_export_refuses_an_output_that_is_a_file_before_exporting(runs, tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("not a directory\n")
    assert main(["export", str(runs["cncp"]), "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert err == f"quietpaw export: error: export directory {target} is an existing file; expected a directory\n"
    assert target.read_text() == "not a directory\n"


@pytest.mark.slow
def test_the_shipped_policy_directory_exports_as_it_is(tmp_path):
    """A shipped policy folder holds policy.pt, no best.pt / last.pt: export must take it (issue 12)."""
    from pathlib import Path

    from quietpaw.deploy.contract import load_exported
    from quietpaw.deploy.export import export_run

    shipped = Path(__file__).resolve().parents[1] / "policies" / "cncp-flat"
    result = export_run(shipped, tmp_path / "out")
    assert result.max_abs_error < 1e-4
    policy = load_exported(tmp_path / "out")
    cost = policy.contract.noise_cost  # the cost it was trained on, with its constants
    assert cost["form"] == "acoustic" and cost["e_ref"] == 2.2 and cost["delta_l_db"] == 20.0


@pytest.mark.slow
def test_the_onnx_file_describes_itself_and_a_disagreeing_policy_json_is_refused(tmp_path):
    """The contract rides in the ONNX metadata_props: a lone policy.onnx loads and walks in sim2sim;
    next to a policy.json that was edited after the export, it is refused naming the field."""
    import json
    import shutil
    from pathlib import Path

    import onnx

    from quietpaw.deploy.contract import ContractError, load_exported
    from quietpaw.deploy.export import export_run
    from quietpaw.deploy.sim2sim import Sim2SimConfig, run_sim2sim

    out = tmp_path / "out"
    export_run(Path(__file__).resolve().parents[1] / "policies" / "cncp-flat", out)
    props = {p.key: json.loads(p.value) for p in onnx.load(str(out / "policy.onnx")).metadata_props}
    assert props == json.loads((out / "policy.json").read_text())  # every field, the same values
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(out / "policy.onnx", lone / "policy.onnx")
    for target in (lone, lone / "policy.onnx"):
        policy = load_exported(target)
        assert list(policy.contract.joint_names) == props["joint_names"] and list(policy.contract.kp) == props["kp"]
    result = run_sim2sim(load_exported(lone / "policy.onnx"), Sim2SimConfig(duration_s=2.0, settle_s=1.0))
    assert not result.fell and result.summary["vx"] > 0.5  # it walks
    edited = json.loads((out / "policy.json").read_text())
    edited["action_scale"][0] *= 2
    (out / "policy.json").write_text(json.dumps(edited))
    with pytest.raises(ContractError, match="field 'action_scale' disagrees with the metadata of policy.onnx"):
        load_exported(out)
