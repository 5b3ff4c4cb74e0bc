"""``hbtool run``: the main study (what ``make run`` calls)."""

from __future__ import annotations

import sys

from hbtool.cli.common import add_model_options, count_bar, print_json


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run the main study (sweeps, spot checks, criterion, Table 4; figures, data, report.md)",
        description="Run the main study and write figures, one NetCDF per sweep and report.md into --out. "
        "Without STUDY.toml: the built-in study (the paper's vehicle, clutches A, B, C, WOT and coast, "
        "1000-4000 r/min). A study file has the format of `hbtool study` (docs/studies.md); --config/--set "
        "change the base vehicle. Finished steps and sweeps are cached in OUT/cache: a second run reuses them.",
        epilog="example: hbtool run --out results",
    )
    p.add_argument("study", nargs="?", metavar="STUDY.toml", help="study file (default: the built-in study)")
    add_model_options(p)
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: results)")
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes for the sweeps (default: one per core)"
    )
    p.add_argument(
        "--scheduler", metavar="ADDRESS", default=None, help="run the sweeps on this dask.distributed scheduler"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.config import load_config
    from hbtool.exceptions import ModelError
    from hbtool.study.run import run_study
    from hbtool.study.spec import default_study, load_study

    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers must be >= 1, got {args.workers}")
    base = load_config(args.config, args.overrides)
    study = load_study(args.study, base) if args.study else default_study(base)
    quiet = args.json or args.no_progress
    n_sweeps = len(study.cases) if "sweeps" in study.steps else 0
    update, close = count_bar(n_sweeps, "sweeps", quiet)

    def step(name: str) -> None:
        if not quiet:
            print(f"[hbtool run] {name}", file=sys.stderr, flush=True)

    try:
        results = run_study(
            study, args.out, workers=args.workers, scheduler=args.scheduler, progress=step, case_progress=update
        )
    finally:
        close()
    if args.json:
        print_json(
            {
                "study": study.name,
                "report": f"{args.out}/report.md",
                "steps": [{"title": r.title, "files": list(r.files), "wall_time_s": r.wall_time_s} for r in results],
            }
        )
    else:
        for r in results:
            print(f"{r.title}: {len(r.files)} files ({r.wall_time_s:.2f} s)")
        print(f"report: {args.out}/report.md")
    return 0
