"""Settings for the whole suite.

Hypothesis's per-example deadline is a wall-clock limit: on a loaded machine (the suite
runs beside other jobs) a slow example is not a failure, so no deadline is set; the
examples themselves still run to completion and every property is checked.
"""

from hypothesis import settings

settings.register_profile("tasr-fil", deadline=None)
settings.load_profile("tasr-fil")
