"""``hbtool study``: a clutch-design study (many sweeps) from a study file."""

from __future__ import annotations

from hbtool.cli.common import count_bar, print_json


def register(sub) -> None:
    p = sub.add_parser(
        "study",
        help="clutch-design study: many engine-speed sweeps, compared and ranked",
        description="Run the engine-speed sweep of every variant x condition of a study file (TOML; see "
        "docs/studies.md) in parallel (a local process pool, or a dask.distributed cluster with "
        "--scheduler), cached per case in OUT/cache, and write OUT/study.nc (cases combined along `case`), "
        "OUT/comparison.png (rattle maps side by side) and OUT/ranking.md. The whole file is checked "
        "before any sweep runs.",
        epilog="example: hbtool study examples/designs.toml --out designs --workers 2",
    )
    p.add_argument("file", metavar="DESIGNS.toml", help="study file")
    p.add_argument("--out", default="designs", metavar="DIR", help="output folder (default: designs)")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="dask.distributed scheduler address (needs the optional extra hbtool[dask])",
    )
    p.add_argument("--check", action="store_true", help="only check the file and list its cases")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from hbtool.exceptions import ModelError
    from hbtool.study.run import run_design_study
    from hbtool.study.spec import load_study

    study = load_study(args.file)
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers must be >= 1, got {args.workers}")
    if args.check:
        summary = {"study": study.name, "variants": list(study.variants), "cases": [c.name for c in study.cases]}
        if args.json:
            print_json(summary)
        else:
            print(f"{study.name}: {len(study.variants)} variants, {len(study.cases)} sweeps; the file is valid")
            for c in study.cases:
                print(f"  {c.name}")
        return 0
    update, close = count_bar(len(study.cases), study.name, args.no_progress)
    try:
        res = run_design_study(study, args.out, workers=args.workers, scheduler=args.scheduler, progress=update)
    finally:
        close()
    ds = res.dataset
    complete = [str(s) == "complete" for s in ds["sweep_status"].values]
    summary = {
        "study": study.name,
        "cases": len(study.cases),
        "variants": len(study.variants),
        "complete": int(sum(complete)),
        "failed": int(sum(str(s) == "failed" for s in ds["sweep_status"].values)),
        "status": {str(c): str(s) for c, s in zip(ds["case"].values, ds["sweep_status"].values)},
        "cached": int(sum(r.cached for r in res.results)),
        "ranking": res.ranking,
        "files": [f"{args.out}/{f}" for f in res.files],
        "wall_time_s": res.wall_time_s,
    }
    if args.json:
        print_json(summary)
    else:
        print(
            f"{study.name}: {summary['complete']} of {len(study.cases)} sweeps complete, {summary['failed']} failed, "
            f"{summary['cached']} from the cache, {res.wall_time_s:.1f} s"
        )
        for k, r in enumerate(res.ranking[:10], start=1):
            free = ", ".join(f"{c} {v:.0f}" for c, v in r["rattle_free_rpm"].items())
            print(
                f"  {k:2d}. {r['variant']}: rattle-free r/min {free}; worst {r['worst_impact']}, "
                f"P-P accel {r['worst_pp_accel']:.3g} m/s^2"
            )
        print(f"written: {', '.join(summary['files'])}")
    return 0 if all(complete) else 1
