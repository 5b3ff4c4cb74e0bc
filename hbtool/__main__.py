"""``python -m hbtool``: the command-line interface."""

from hbtool.cli import main

raise SystemExit(main())
