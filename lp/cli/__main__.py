"""``python -m lp.cli``: the same as the ``lp`` command."""
import sys

from lp.cli import main

sys.exit(main())
