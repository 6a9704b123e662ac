"""``python -m radsim COMMAND ...``: the same as the ``radsim`` command."""
import sys

from .cli import main

sys.exit(main())
