"""Unsafe exported policies for the deploy's checks and pre-flight (SPEC Sec. 5, "safety first";
docs/reliability.md, third round): edits of a policy.json and an ONNX graph that no bound on policy.json
catches, built alike by the tests and by benchmarks/bad_input.py."""

import io

import torch


def swap_joint_terms(meta: dict) -> None:
    """policy.json's `joint_pos` and `joint_vel` observation terms swapped in place (sizes agree, so only the
    behaviour tells)."""
    names = [t["name"] for t in meta["observation"]]
    i, j = names.index("joint_pos"), names.index("joint_vel")
    meta["observation"][i], meta["observation"][j] = meta["observation"][j], meta["observation"][i]


def huge_output_onnx(obs_dim: int) -> bytes:
    """An ONNX graph that answers every observation of `obs_dim` numbers with actions of 1e30 (no clipping
    inside)."""

    class Huge(torch.nn.Module):
        def forward(self, obs):
            return obs[:, :12] * 0.0 + 1e30

    buffer = io.BytesIO()
    torch.onnx.export(Huge(), (torch.zeros(1, obs_dim),), buffer, input_names=["obs"], output_names=["actions"],
                      dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}}, dynamo=False)
    return buffer.getvalue()
