"""Fixed-point constants and tables the flight controller is compiled with.

These are the firmware's own copy of the vehicle model (a real board is flashed with constants,
it does not read the simulator's parameter file): integers derived once from
plant/data/thesis.toml by the formulas beside each, and checked against that file by
tests/firmware/test_controller_constants.py. firmware/c/qc_tables.h is generated from this module
(`python -m firmware.cgen`), and a test checks it is current.

Q formats (fractional bits): angles deg Q20 (the MTi-G's 12.20), angular rates deg/s Q16,
accelerations deg/s^2 or m/s^2 Q16, heights m Q16, forces N Q16, torques N m Q24, Omega^2 in
rad^2 s^-2 Q0, voltages mV Q0.
"""

from __future__ import annotations

import math

DT_HZ = 100                      # control cycles per second: the IMU frame period is 10 ms (ch. 9.3)

# --- vehicle (thesis ch. 6; facts.md) ---
M_Q16 = 65536                    # m = 1.0 kg                        round(m * 2^16)
G_Q16 = 642908                   # g = 9.81 m/s^2                    round(g * 2^16)
IXX_Q32 = 607187                 # Ixx * pi/180 = 8.1e-3 * pi/180 N m per deg/s^2, Q32
IYY_Q32 = 607187                 # Iyy * pi/180
IZZ_Q32 = 1064451                # Izz * pi/180 = 14.2e-3 * pi/180
INV_4B_Q8 = 1180812              # 1/(4 b), b = 54.2e-6 N s^2: rad^2 s^-2 per N, Q8   (eq. 3.21 inverted)
INV_2LB_Q8 = 10049462            # 1/(2 l b), l = 0.235 m: rad^2 s^-2 per N m, Q8
INV_4D_Q8 = 58181818             # 1/(4 d), d = 1.1e-6 N m s^2: rad^2 s^-2 per N m, Q8

# --- motor DC gain at hover (eq. 3.47 at steady state, linearised at Omega_H; docs/controller.md) ---
W2_HOVER = 45249                 # Omega_H^2 = m g / (4 b)                      rad^2 s^-2
V_HOVER_MV = 8445                # v_H = K_E N Omega_H + R d Omega_H^2 / (K_M eta N)   mV
KDC_MV_Q16 = 6797                # dv/d(Omega^2) at hover = (-A_P / B_P) / (2 Omega_H), mV per rad^2 s^-2, Q16
W2_MAX = 200000                  # clamp of a commanded Omega^2 (above any reachable speed: ~270 rad/s at 11 V)
U1_MAX_Q16 = 20 * 65536          # thrust command clamp, N (4 b Omega_max^2 is ~15.7 N)

# --- supply and PWM (eq. 6.56: v = VDD code / 255) ---
VDD_NOMINAL_MV = 11000           # used when the MCU reports no supply measurement (vdd_mv < 1000)
CODE_MAX = 255

# --- sensors (ch. 7) ---
# The Sharp IR feeds the STR730's 10-bit ADC with Vref = 5 V (the STR730 runs from the 5 V
# supply): code = V / 5 V * 1023. This is the one place that choice is made.
IR_VREF_MV = 5000
ADC_FULL = 1023
IR_MIN_MM = 100                  # GP2D12 is specified from 10 cm: closer, its output folds back
SONAR_MIN_CM = 3                 # SRF08 shortest range it reports; shorter echoes are clamped here
SONAR_MAX_CM = 600               # SRF08 with the default range register: 255*43+43 mm ~ 11 m; we trust 6 m

# The GP2D12 characteristic (docs/facts.md), mV -> cm.
GP2D12_MV_CM = (
    (2450, 10), (2125, 12), (1860, 14), (1660, 16), (1520, 18), (1380, 20), (975, 30), (850, 35),
    (760, 40), (680, 45), (620, 50), (580, 55), (540, 60), (510, 65), (480, 70), (450, 75), (420, 80),
)


def build_ir_table() -> tuple[tuple[int, int], ...]:
    """The 34-point (ADC code, distance mm) table of ch. 7.2, descending code.

    The 17 datasheet points, a midpoint between each pair (16) and one point at 85 cm (1): the
    inserted voltages are interpolated linearly in 1/(d + 0.42 cm), the GP2D12's near-hyperbolic
    law, so that the firmware's linear interpolation between table points stays close to the curve.
    """
    c = 0.42

    def between(p0: tuple[float, float], p1: tuple[float, float], d: float) -> float:
        (v0, d0), (v1, d1) = p0, p1
        x0, x1, x = 1 / (d0 + c), 1 / (d1 + c), 1 / (d + c)
        return v0 + (v1 - v0) * (x - x0) / (x1 - x0)

    pts: list[tuple[float, float]] = []
    for p0, p1 in zip(GP2D12_MV_CM, GP2D12_MV_CM[1:]):
        pts.append(p0)
        dm = (p0[1] + p1[1]) / 2
        pts.append((between(p0, p1, dm), dm))
    pts.append(GP2D12_MV_CM[-1])
    pts.append((between(GP2D12_MV_CM[-2], GP2D12_MV_CM[-1], 85), 85))
    table = tuple((round(v * ADC_FULL / IR_VREF_MV), round(d * 10)) for v, d in pts)
    codes = [t[0] for t in table]
    assert len(table) == 34 and codes == sorted(codes, reverse=True) and len(set(codes)) == 34
    return table


IR_TABLE = build_ir_table()

# cos(k degrees), k = 0..90, Q30, linearly interpolated by the controller (error < 4e-5).
COS_Q30 = tuple(round(math.cos(math.radians(k)) * (1 << 30)) for k in range(91))

# --- height observer (firmware/control/zobs.py) ---
# The thrust reaches the vehicle through the motor pole of eq. 3.50, a = -A_P = 22.5 1/s
# (tau = 44 ms); the observer follows the commanded acceleration through the same pole,
# discretised by backward Euler at the 10 ms cycle: alpha = dt / (tau + dt), Q16.
ZOBS_AM_ALPHA_Q16 = 12136        # round(65536 * 10 / (10 + 44.0))
ZOBS_FLOOR_Q24 = SONAR_MIN_CM * 167772   # the ground as the SRF08 reads it (its 3 cm minimum), m Q24 (0.01 m = 167772)
ZOBS_HIST = 16                   # cycles of estimate history kept for the sensors' lags (ring, power of 2)
