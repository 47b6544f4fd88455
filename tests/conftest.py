import matplotlib

matplotlib.use("Agg")

import os

from hypothesis import settings

# property tests draw the same examples on every run, so CI cannot fail on a new draw that nobody saw
# locally; `HYPOTHESIS_PROFILE=explore pytest` draws fresh examples (and keeps a failure database)
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))
