"""round() of a float, written out so that it compiles to C (quadhil/compiled.py; docs/design.md,
"Compiled Python": the builtin round() stays a generic call from compiled code)."""

from __future__ import annotations

import math


def round_half_even(x: float) -> int:
    """round(x) for a finite float: the nearest int, ties to even (the same int).
    x - floor(x) is exact for every finite double, so the tie test is exact."""
    f = math.floor(x)
    d = x - f
    if d > 0.5 or (d == 0.5 and f & 1):
        return f + 1
    return f
