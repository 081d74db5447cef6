"""Suite-wide: the settled-column cache is off unless a test turns it on.

A reused packing gives the same result but a smaller cost.particle_steps, and many tests
compare two runs' results; tests/runout/test_settled_cache.py turns it on with its own
folder. Service subprocesses (tests/service/service_support.py strips RUNOUT_*) keep the
product default, `<artifacts>/settled`.
"""

import os

os.environ.setdefault("RUNOUT_SETTLED_CACHE_DIR", "off")
