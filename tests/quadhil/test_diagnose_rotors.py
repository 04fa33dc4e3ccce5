"""The rotor-speed reconstruction (quadhil/diagnose/rotors.py) is the plant's eq. 3.47 with the
motor-side effects: held against plant.batch stepping the same codes at 1 ms."""

from __future__ import annotations

import numpy as np
import pytest

from plant.batch import advance_batch
from plant.model import hover_state
from plant.params import load_params
from quadhil.diagnose import rotors

P = load_params()


def _codes(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    codes = np.clip(196 + np.cumsum(rng.integers(-4, 5, (n, 4)), axis=0) % 50 - 25, 0, 255).astype(float)
    codes[150:170] = 0          # motors off for a while: the rotors spin down, never negative
    codes[170:180] = 255        # full throttle
    vdd = 11.0 + 0.2 * np.sin(t)
    return t, codes, vdd


def _plant_speeds(t, codes, vdd, fx, w0, lanes):
    X = np.tile(hover_state(P, 1.0), (lanes, 1))
    X[:, 12:] = w0
    body = X[0, :12].copy()
    out = np.empty((lanes, t.size, 4))
    for k in range(t.size):
        out[:, k] = X[:, 12:]
        X = advance_batch(X, np.tile(codes[k] * vdd[k] / 255, (lanes, 1)), P, fx, dt=0.001, n_steps=10, vdd_v=vdd[k])
        X[:, :12] = body
    return out


def test_rotor_speeds_match_the_plant_for_base_weak_motor_and_deadzone():
    t, codes, vdd = _codes(400)
    loss = np.zeros((3, 4))
    loss[1, 2] = 0.3                      # weak motor 3: its drag in eq. 3.47 is (1 - loss) d
    dz = np.array([0.0, 0.0, 0.8])
    W = rotors.reconstruct(t, codes, vdd, P, loss=loss, deadzone_v=dz)
    fx = {"weak_motor": {"motor": np.array([1.0, 3.0, 1.0]), "loss": np.array([0.0, 0.3, 0.0])},
          "motor_deadzone": {"deadzone_v": dz}}
    ref = _plant_speeds(t, codes, vdd, fx, W[:, 0], 3)
    assert np.abs(W - ref).max() < 1e-6
    # the weak rotor spins faster at the same code (less drag), the deadzone rotors slower
    assert W[1, -1, 2] > W[0, -1, 2] + 1.0
    assert np.all(W[2, -1] < W[0, -1] - 1.0)
    assert W.min() >= 0.0


def test_rotor_speeds_match_the_plant_under_battery_sag():
    t, codes, vdd = _codes(400, seed=1)
    W = rotors.reconstruct(t, codes, vdd, P, r_int_ohm=np.array([0.2]))
    ref = _plant_speeds(t, codes, vdd, {"battery_sag": {"internal_resistance_ohm": np.array([0.2])}}, W[:, 0], 1)
    assert np.abs(W - ref).max() < 5e-3            # rad/s (of ~200): RK4 at 10 ms against the plant at 1 ms
    base = rotors.reconstruct(t, codes, vdd, P)
    assert np.all(W[0, 200:] <= base[0, 200:] + 1e-9)   # a sagging supply never spins a rotor faster


@pytest.mark.parametrize("code", [60, 196, 255])
def test_steady_speed_balances_eq_3_47(code):
    v = 11.0 * code / 255
    w = rotors.steady_speed(P, np.array([v]))[0]
    a, d, b = rotors.motor_coeffs(P)
    assert abs(-a * w - d * w * w + b * v) < 1e-9 * b * v
    if code == 196:
        assert abs(w - 212.7) < 3.0       # facts.md: hover needs code ~196 at 11 V, Omega_H ~ 212.7
