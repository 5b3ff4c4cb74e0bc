"""``hbtool run``: the main study on the vehicle (what ``make run`` calls)."""

from __future__ import annotations

import sys

from hbtool.cli.common import add_model_options, load_vehicle_from_args


def register(sub) -> None:
    p = sub.add_parser("run", help="run the main study (figures, data, report.md)",
                       description="Run the main study on the vehicle (default: the paper's) and write "
                       "figures, data files and report.md into --out.", epilog="example: hbtool run --out results")
    add_model_options(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: results)")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.study import run_study

    v = load_vehicle_from_args(args)
    results = run_study(v, args.out, progress=lambda name: print(f"[hbtool run] {name}", file=sys.stderr))
    for r in results:
        print(f"{r.title}: {', '.join(r.files)} ({r.wall_time_s:.2f} s)")
    print(f"report: {args.out}/report.md")
    return 0
