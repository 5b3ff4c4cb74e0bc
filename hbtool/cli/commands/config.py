"""``hbtool config show``: print the configuration (default merged with --config/--set)."""

from __future__ import annotations

from hbtool.cli.common import add_model_options, print_json


def register(sub) -> None:
    p = sub.add_parser(
        "config",
        help="show the vehicle configuration",
        description="Print the configuration as TOML (or JSON): the built-in "
        "vehicle merged with --config and --set. Save it, edit it, pass it back with --config.",
    )
    csub = p.add_subparsers(dest="action", metavar="ACTION")
    csub.required = True
    show = csub.add_parser(
        "show",
        help="print the configuration",
        description="Print the configuration (validated) as TOML or, with --json, JSON.",
    )
    add_model_options(show)
    show.add_argument("--json", action="store_true", help="print JSON instead of TOML")
    show.set_defaults(func=run_show)


def run_show(args) -> int:
    from hbtool.config import dumps_toml, load_config, vehicle_from_config

    cfg = load_config(args.config, args.overrides)
    vehicle_from_config(cfg)  # validate before printing
    if args.json:
        print_json(cfg)
    else:
        print(dumps_toml(cfg), end="")
    return 0
