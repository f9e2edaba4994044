"""`quietpaw report`: paper Tables I and II and Figs. 3 and 6 from evaluation folders."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "report",
        help="write report.md (Tables I, II, the claims' verdicts) and figures from evaluation folders",
        description="Read EVAL_DIR/eval.csv of each folder and write DIR/report.md with the "
        "paper's Tables I and II, a verdict on each of its claims (also DIR/claims.json), plus "
        "Pareto-front, cost-vs-impact and epsilon-curve PNGs.",
    )
    parser.add_argument("eval_dirs", nargs="+", metavar="EVAL_DIR", help="folder holding an eval.csv")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--ref-cost", type=float, default=1.0, metavar="COST",
                        help="hypervolume reference point: normalized cost (default 1.0)")
    parser.add_argument("--ref-tracking", type=float, default=1.5, metavar="M_PER_S",
                        help="hypervolume reference point: tracking error in m/s (default 1.5)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from quietpaw.evaluation.report import CLAIMS_NAME, CSV_NAME, REPORT_NAME, write_report
    from quietpaw.outputs import Output, check_outputs

    for name, value in (("--ref-cost", args.ref_cost), ("--ref-tracking", args.ref_tracking)):
        if not 0 < value < float("inf"):
            raise ValueError(f"{name} {value}: expected a reference point > 0 (the hypervolume's worst corner)")
    check_outputs([Output("--out", args.out, directory=True, names=(REPORT_NAME, CSV_NAME, CLAIMS_NAME))],
                  read_dirs=[("evaluation", d) for d in args.eval_dirs])
    path = write_report(args.eval_dirs, args.out, ref=(args.ref_cost, args.ref_tracking))
    print(f"wrote {path}")
    return 0
