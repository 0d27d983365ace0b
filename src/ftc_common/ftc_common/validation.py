"""Input checks shared by the stages (pure: used by the nodes and by offline reprocessing)."""
from __future__ import annotations

import math


class InvalidInput(ValueError):
    """An input message holds a value the stage must not use (NaN, inf)."""


def finite(*values: float) -> None:
    """Raise InvalidInput unless every value is a finite number."""
    if all(map(math.isfinite, values)):
        return
    for v in values:
        if not math.isfinite(v):
            raise InvalidInput(f"non-finite value {v!r}")

