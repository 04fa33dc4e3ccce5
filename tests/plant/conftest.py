from __future__ import annotations

import pytest

from plant.params import derived, load_params


@pytest.fixture(scope="session")
def P():
    return load_params()


@pytest.fixture(scope="session")
def D(P):
    return derived(P)
