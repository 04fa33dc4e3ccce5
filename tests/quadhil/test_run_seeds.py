"""The default flight holds the thesis's figures for other noise seeds too, and never flies away.

(Seed 4 flew away at take-off in one intermediate build: the height estimate stuck below the
truth with both sensors out of range, and the vehicle climbed to 6 km.)"""

from __future__ import annotations

import numpy as np
import pytest

from quadhil.run import fly
from quadhil.scenario import load_scenario
from quadhil.summary import summarize


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 4, 7])
def test_other_seeds_reach_the_thesis_figures_without_flying_away(seed):
    sc = load_scenario("default")
    f = fly(sc, seed=seed)
    assert np.max(f.columns["z_m"]) < 0.8                     # asked for 0.5 m at most
    figures = summarize(f.columns, sc)["thesis_figures"]
    missed = {k: (v["value"], v["limit"]) for k, v in figures.items() if not v["pass"]}
    assert not missed, missed
