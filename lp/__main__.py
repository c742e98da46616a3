"""``python -m lp``: the command line (lp.cli)."""
import sys

from lp.cli import main

sys.exit(main())
