"""Test-suite settings.

Property-based tests (hypothesis) draw their inputs from a fixed seed by default, so
that ``make test`` (and CI) runs the same examples every time; set
``HYPOTHESIS_PROFILE=explore`` to draw new ones on each run when looking for bugs
(an input that fails is then kept in the test as an ``@example``).
"""

import os

from hypothesis import settings

settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))
