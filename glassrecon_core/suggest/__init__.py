"""Pre-labelling and the method it enables: suggested frame points and a plane per glass pane
from the sensor's ring around the mask (:mod:`.frames`: robust plane fit, points spread
around the hull, confidence with warnings; ``glassrecon suggest``, ``POST .../suggest``;
its ring plane and hull geometry in :mod:`.ringfit`). The ``planes`` alignment method that
uses these planes is an alignment method like the others: :mod:`glassrecon_core.alignment.planes`.
"""

from .frames import (
    SUGGESTIONS_DIR,
    WARNING_CODES,
    SampleSuggestions,
    Suggestion,
    SuggestOptions,
    SuggestWarning,
    ring_width_px,
    suggest_instance,
    suggest_sample,
    suggestion_path,
    write_suggestions,
)

__all__ = [
    "SUGGESTIONS_DIR",
    "SampleSuggestions",
    "SuggestOptions",
    "SuggestWarning",
    "Suggestion",
    "WARNING_CODES",
    "ring_width_px",
    "suggest_instance",
    "suggest_sample",
    "suggestion_path",
    "write_suggestions",
]
