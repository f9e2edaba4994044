"""`quietpaw export`: a checkpoint as ONNX + policy.json for deployment (paper Sec. IV-D)."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="export a trained policy as policy.onnx + policy.json",
        description="Write DIR/policy.onnx (normalization, epsilon input and action clipping inside the graph) "
                    "and DIR/policy.json (joint order, default pose, action scale, gains, observation layout, "
                    "command layout, gait clock, epsilon range), then check onnxruntime against torch.")
    p.add_argument("run", metavar="RUN", help="run directory (from quietpaw train)")
    p.add_argument("--checkpoint", default="best", metavar="best|last|PATH",
                   help="which checkpoint: best (default), last, or a .pt file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true",
                   help="replace an export of another policy (other method, checkpoint or iteration) in DIR")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from quietpaw.api import export

    torch.set_num_threads(1)
    result = export(args.run, args.out, args.checkpoint, force=args.force)
    print(f"{result.onnx_path}, {result.json_path}: onnxruntime matches torch to {result.max_abs_error:.2g}")
    return 0
