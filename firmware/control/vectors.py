"""Test vectors for the C reference: sequences of control cycles (the state matters) with the
Python controller's outputs, written as one CSV (`quadhil firmware vectors`).

Columns: seq, step, param_id, param_value, the ControllerInputs fields, param_result, the
OUTPUT_FIELDS. A new seq starts from the power-on state with the default tunables; a non-zero
param_id is applied before that row's cycle (param_result: 0 applied, 1 unknown id, 2 out of
range, as the C's qc_set_param returns). firmware/c/driver.c reads the same file.

The first sequences are fixed edge cases (saturation, the +/-180 wrap, integrator limits, zero
heights, dropouts, extreme and int32-corner inputs, every tunable at its limits, ground idle);
the rest are random, drawn from
random.Random(seed), so the same seed gives the same bytes.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from pathlib import Path

from firmware import tunables
from firmware.controller import INPUT_FIELDS, OUTPUT_FIELDS, Controller
from firmware.fixed import INT32_MAX, INT32_MIN

HEADER: tuple[str, ...] = ("seq", "step", "param_id", "param_value", *INPUT_FIELDS,
                           "param_result", *OUTPUT_FIELDS)
_RESULT = {None: 0, "unknown id": 1, "out of range": 2}
Q20 = 1 << 20
_IDX = {n: i for i, n in enumerate(INPUT_FIELDS)}

Row = tuple[int, int, list[int]]   # (param_id, param_value, inputs)


def _base(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0, sonar_cm: int = 10,
          ir_code: int = 300, rc=(1500, 1500, 1000, 1500, 2000)) -> list[int]:
    return [1, round(roll * Q20), round(pitch * Q20), round(yaw * Q20), 1, sonar_cm, 1, ir_code, 1,
            *rc, 0, 11000]


def _with(x: list[int], **kw: int) -> list[int]:
    y = list(x)
    for k, v in kw.items():
        y[_IDX[k]] = v
    return y


def edge_sequences() -> list[list[Row]]:
    """Hand-made sequences for the corners a random draw would rarely hit."""
    seqs: list[list[Row]] = []
    hover = (1500, 1500, 1100, 1500, 2000)
    # 1. saturation: huge roll/pitch errors and full sticks, motors at 0 and 255
    seqs.append([(0, 0, _base(roll=90 * (-1) ** k, pitch=-60, rc=(2000, 1000, 2000, 2000, 2000)))
                 for k in range(60)])
    # 2. the +/-180 wrap: yaw crossing 180 -> -180 both ways, and a yaw-rate reference wrapping
    seqs.append([(0, 0, _base(yaw=((170 + 2 * k + 180) % 360) - 180, rc=(1500, 1500, 1100, 2000, 2000)))
                 for k in range(100)])
    seqs.append([(0, 0, _base(yaw=((-170 - 3 * k + 180) % 360) - 180, rc=(1500, 1500, 1100, 1000, 2000)))
                 for k in range(100)])
    # 3. integrator limits: a constant error long enough to hit ILIM, then reversed
    seqs.append([(0, 0, _base(roll=5 if k < 250 else -5, pitch=-5, yaw=30, sonar_cm=5, ir_code=600, rc=hover))
                 for k in range(400)])
    # 4. zero heights: sonar no echo (0), IR at its code limits, on the ground
    seqs.append([(0, 0, _base(sonar_cm=[0, 1, 2, 3][k % 4], ir_code=[1023, 0, 501, 81][k % 4], rc=hover))
                 for k in range(80)])
    # 5. dropouts: IMU silent > 3 cycles (ramp down), SONAR errors, IR errors, RC lost (descent)
    rows: list[Row] = []
    for k in range(300):
        x = _base(sonar_cm=40, ir_code=170, rc=(1500, 1500, 1400, 1500, 2000))
        if 20 <= k < 60:
            x = _with(x, sonar_status=2)
        if 40 <= k < 90:
            x = _with(x, ir_status=2)
        if 100 <= k < 180:
            x = _with(x, rc_status=0)
        if k >= 220:
            x = _with(x, imu_status=0 if k % 50 < 45 else 2)
        if 200 <= k < 210:
            x = _with(x, rc5_us=1000)
        rows.append((0, 0, x))
    seqs.append(rows)
    # 6. extreme and int32-corner inputs everywhere
    corners = [INT32_MIN, INT32_MIN + 1, -1, 0, 1, INT32_MAX - 1, INT32_MAX]
    rows = []
    for k in range(200):
        x = [corners[(k * (i + 3) + i) % len(corners)] for i in range(len(INPUT_FIELDS))]
        if k % 3:
            x[_IDX["imu_status"]] = 1
            x[_IDX["rc_status"]] = 1
            for i in range(5):
                x[_IDX["rc1_us"] + i] = (1000, 2000, 1100, 1500, 2000)[i]
        rows.append((0, 0, x))
    seqs.append(rows)
    # 7. parameters: every id at its min and max, unknown ids and out-of-range values
    rows = []
    for t in tunables.TUNABLES:
        rows.append((t.id, t.max, _base(roll=3, pitch=-2, rc=hover)))
        rows.append((t.id, t.max + 1, _base(roll=3, rc=hover)))
        rows.append((t.id, t.min, _base(roll=-3, rc=hover)))
        rows.append((t.id, t.min - 1, _base(rc=hover)))
    rows += [(0, 5, _base()), (999, 1, _base()), (-1, 0, _base()), (INT32_MAX, INT32_MIN, _base())]
    seqs.append(rows)
    # 8. ground idle and take-off: on the ground with the throttle down, then up, then down
    seqs.append([(0, 0, _base(sonar_cm=3 if k < 40 or k >= 90 else 3 + (k - 40) // 5, ir_code=501,
                              yaw=10.0 + k, rc=(1500, 1500, 1000 if k < 30 or k >= 80 else 1100, 1800, 2000)))
                 for k in range(120)])
    # 9. RC lost, then both height sensors silent: the blind descent, then motors off
    seqs.append([(0, 0, _with(_base(sonar_cm=50, ir_code=127, rc=(1500, 1500, 1100 if k < 5 else 1500, 1500, 2000)),
                              rc_status=1 if k < 10 else 0, sonar_status=1 if k < 30 else 0,
                              ir_status=1 if k < 30 else 0))
                 for k in range(620)])
    # 10. the height observer: SONAR every 7th cycle and IR every 4th on a climb and descent,
    # both silent for a while (the estimate held, then restarted), ZOBS_ON off and on again,
    # the lags and gains at their limits, and a saturating climb with no corrections
    zob = {n: tunables.BY_NAME[n] for n in ("ZOBS_ON", "SONAR_LAG", "IR_LAG", "ZOBS_L1", "ZOBS_L2", "ZOBS_L3")}
    sets = {250: (zob["ZOBS_ON"].id, 0), 300: (zob["ZOBS_ON"].id, 1), 320: (zob["SONAR_LAG"].id, 15),
            330: (zob["IR_LAG"].id, 1), 350: (zob["ZOBS_L1"].id, zob["ZOBS_L1"].max),
            360: (zob["ZOBS_L2"].id, zob["ZOBS_L2"].max), 370: (zob["ZOBS_L3"].id, zob["ZOBS_L3"].max),
            420: (zob["ZOBS_L1"].id, 0), 421: (zob["ZOBS_L2"].id, 0), 422: (zob["ZOBS_L3"].id, 0)}
    rows = []
    for k in range(700):
        cm = 10 + (k % 200 if k % 400 < 200 else 200 - k % 200) // 4
        silent = 150 <= k < 175
        x = _with(_base(sonar_cm=cm, ir_code=max(81, 600 - 8 * cm),
                        rc=(1500, 1500, 1000 + min(1000, 4 * k) if k < 420 else 2000, 1500, 2000)),
                  sonar_status=0 if silent or k % 7 else 1, ir_status=0 if silent or k % 4 else 1)
        rows.append((*sets.get(k, (0, 0)), x))
    seqs.append(rows)
    return seqs


def random_sequence(rng: random.Random, n_cycles: int) -> list[Row]:
    """One flight-like sequence: arm, fly with noise and wraps, with random dropouts and corners."""
    p_imu = rng.choice((1.0, 1.0, 0.9, 0.6))
    p_err = rng.choice((0.0, 0.01, 0.1))
    p_extreme = rng.choice((0.0, 0.0, 0.01, 0.05))
    p_param = rng.choice((0.0, 0.02))
    son_period, ir_period = rng.randint(5, 9), rng.randint(3, 5)
    roll, pitch, yaw = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-180, 180)
    z = rng.uniform(0, 1.2)
    rc = [1500, 1500, 1000, 1500, 2000 if rng.random() < 0.9 else 1000]
    rc_gap = 0
    rows: list[Row] = []
    for k in range(n_cycles):
        roll = max(-90.0, min(90.0, roll + rng.gauss(0, 0.5)))
        pitch = max(-90.0, min(90.0, pitch + rng.gauss(0, 0.5)))
        yaw = ((yaw + rng.gauss(0, 8) + 180) % 360) - 180
        z = max(0.0, min(3.0, z + rng.gauss(0, 0.01)))
        if k > 5 and rng.random() < 0.05:
            rc = [rng.randint(1000, 2000) for _ in range(4)] + [rc[4]]
        if rng.random() < 0.01:
            rc[4] = 3000 - rc[4]
        if rc_gap == 0 and rng.random() < 0.02:
            rc_gap = rng.randint(1, 25)
        rc_status = 0 if rc_gap else (1 if k % 2 == 0 else 0)
        rc_gap = max(0, rc_gap - 1)
        imu_status = 1 if rng.random() < p_imu else 0
        if rng.random() < p_err:
            imu_status = 2
        son_status = 1 if k % son_period == 0 else 0
        if rng.random() < p_err:
            son_status = 2
        ir_status = 1 if k % ir_period == 0 else 0
        if rng.random() < p_err:
            ir_status = 2
        slant = z / max(0.2, abs(math.cos(math.radians(roll))))
        ir_code = max(0, min(1023, round(60 / (slant + 0.05)) + rng.randint(-3, 3)))
        x = [imu_status, round(roll * Q20), round(pitch * Q20), round(yaw * Q20), son_status,
             max(0, round(slant * 100) + rng.randint(-1, 1)), ir_status, ir_code, rc_status,
             *rc, rng.choice((0, 0, 0, 1, 8, 15)) if rng.random() < 0.05 else 0,
             rng.choice((0, 11000, rng.randint(9000, 12600)))]
        if rng.random() < p_extreme:
            i = rng.randrange(len(x))
            x[i] = rng.choice((INT32_MIN, INT32_MAX, rng.randint(INT32_MIN, INT32_MAX), -1,
                               rng.randint(-5000, 5000)))
        pid = pval = 0
        if rng.random() < p_param:
            t = rng.choice(tunables.TUNABLES)
            pid = t.id if rng.random() < 0.9 else rng.randint(0, 300)
            pval = rng.randint(t.min, t.max) if rng.random() < 0.8 else rng.choice(
                (t.min - 1, t.max + 1, INT32_MIN, INT32_MAX))
        rows.append((pid, pval, x))
    return rows


def sequences(n: int, seed: int, cycles: int = 100) -> Iterator[list[Row]]:
    """The edge sequences, then random ones, until n rows in total (the last one cut to fit)."""
    rng = random.Random(seed)
    left = n
    for s in edge_sequences():
        if left <= 0:
            return
        yield s[:left]
        left -= len(s[:left])
    while left > 0:
        s = random_sequence(rng, min(cycles, left))
        yield s
        left -= len(s)


def run(n: int, seed: int, cycles: int = 100) -> Iterator[list[int]]:
    """Every CSV row (ints), the Python controller's outputs included."""
    for seq, rows in enumerate(sequences(n, seed, cycles)):
        c = Controller()
        for step, (pid, pval, x) in enumerate(rows):
            result = _RESULT[c.set_param(pid, pval)] if pid else 0
            yield [seq, step, pid, pval, *x, result, *c.step_list(x)]


def write_csv(path: Path | str, n: int, seed: int, cycles: int = 100) -> int:
    """Write the vectors CSV; returns the number of rows."""
    count = 0
    with open(path, "w", newline="\n") as f:
        f.write(",".join(HEADER) + "\n")
        for row in run(n, seed, cycles):
            f.write(",".join(map(str, row)) + "\n")
            count += 1
    return count
