"""``python -m drake_collab.sweep CONFIG --out DIR``: the same as ``drake-collab sweep``."""

import sys

# Run the imported module's function, so Dask pickles tasks by reference
# (drake_collab.sweep.tasks.run_job_task), not by value from __main__.
from drake_collab.sweep.command import main

sys.exit(main())
