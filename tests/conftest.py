"""Test-wide settings.

Hypothesis explores new random examples on every local run (that is how the budget-stride
bug was found); on CI (``CI`` set) it is derandomized, so a submission's result does not
depend on the luck of the draw. A failure found locally becomes an ``@example``.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
