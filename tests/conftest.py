"""Hypothesis profiles for the whole suite.

``ci``: few examples, derandomized (the same examples on every run, so a red build is never luck)
and no example database. ``dev``: more examples, random, with the database, so local runs keep
exploring and replay what failed before. Chosen by ``HYPOTHESIS_PROFILE``; otherwise ``ci`` when
the ``CI`` environment variable is set, else ``dev``. A test that needs its own count (a slow
simulation, a cheap property worth hundreds of cases) keeps an explicit ``@settings``.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

# Both start from Hypothesis' own defaults, not from whatever profile it loaded by itself (it
# loads its built-in "ci" when it sees a CI variable).
settings.register_profile(
    "ci",
    settings.get_profile("default"),
    max_examples=25,
    derandomize=True,
    database=None,
    deadline=None,  # shared CI machines: wall-clock deadlines would fail at random
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", settings.get_profile("default"), max_examples=100, deadline=None)
settings.load_profile(
    os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev"))
