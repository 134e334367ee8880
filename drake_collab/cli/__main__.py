"""``python -m drake_collab.cli``: the same as ``drake-collab``."""

import sys

from drake_collab.cli.main import main

sys.exit(main())
