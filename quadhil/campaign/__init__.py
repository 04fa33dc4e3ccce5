"""`quadhil campaign`: many flights (or many logs) on Dask, from a laptop to a cluster.

Modules, one job each: spec.py (the campaign TOML: parsing and validation), inputs.py (what a
flight may vary and how each input is checked and applied), draw.py (grids and seeded random
draws into one specification per flight), flight.py (one flight from its specification to its
row of figures: what a worker runs), store.py (each result written atomically as it completes;
results.parquet and summary.csv), engine.py (the Dask execution and the progress line),
report.py (report.md and its plots), fleet.py (`quadhil campaign diagnose`: many logs),
cli.py (the command). Format and behaviour: docs/campaigns.md.
"""

from __future__ import annotations

import importlib.util

from quadbase.errors import InputError

# What campaigns need beyond quadhil itself: pyproject.toml's `campaign` extra (the Dask
# dashboard's bokeh, in the extra too, is optional: engine.py says when it is missing). A plain
# `pip install .` leaves them out: the flights, the replays and the HIL need none of them.
EXTRA = ("dask", "distributed", "pyarrow")


def extra_missing() -> list[str]:
    """The campaign extra's packages that this Python cannot import."""
    return [name for name in EXTRA if importlib.util.find_spec(name) is None]


def require_extra(what: str = "") -> None:
    """InputError (one line, exit 2) when the campaign extra is not installed; `what` names the
    option that needs it."""
    missing = extra_missing()
    if missing:
        raise InputError(f"{what + ': ' if what else ''}the campaign extra is not installed "
                         f"({', '.join(missing)} missing): pip install {' '.join(EXTRA)} bokeh, "
                         "or install quadhil with pip install '.[test,campaign]'")
