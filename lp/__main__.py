"""``python -m lp``: the command line (lp.cli)."""
import sys

from .cli import main

sys.exit(main())
