import sys

from hbtool.cli import main

sys.exit(main())
