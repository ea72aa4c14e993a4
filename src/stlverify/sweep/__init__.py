"""Many independent Q-learning runs (seeds × parameters) on a local process pool or a Dask cluster."""

from stlverify.sweep.runs import *  # noqa: F403 - the module moves here whole, first
from stlverify.sweep.runs import __all__  # noqa: F401
