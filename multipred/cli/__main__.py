"""``python -m multipred.cli``: the same as the ``multipred`` console script."""

import sys

from multipred.cli import main

sys.exit(main())
