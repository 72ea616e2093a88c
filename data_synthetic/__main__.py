"""``python -m data_synthetic``: see :mod:`data_synthetic.cli`."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
