"""Each input a campaign varies reaches the flight it names: the plant's parameter set, an
effect, a controller tunable, the sensors' noise, a SONAR, IMU or IR dropout, an RC signal
loss, a wind and a disturbance torque; and a flight's task never raises (flight.fly_one, what
a Dask worker runs, called here directly)."""

from __future__ import annotations

import json

import numpy as np

from quadhil.campaign.flight import fly_one, fly_setup
from quadhil.campaign.inputs import setup
from quadhil.scenario import resolve


def _spec(scenario: str, **inputs):
    text, _ = resolve(scenario)
    return {"campaign": "t", "index": 0, "seed": 3, "scenario": {"name": scenario, "text": text},
            "params": {"name": None, "text": None}, "effects": [], "inputs": {"scenario": scenario, **inputs}}


def _fly(scenario: str, **inputs):
    rec = fly_one(json.dumps(_spec(scenario, **inputs)))
    assert rec["error"] is None, rec["error"]
    return rec["figures"]


def test_a_sonar_dropout_in_the_low_hover_is_seen_by_the_firmware_and_breaks_the_height_bound():
    base = _fly("low-hover", duration_s=12.0)
    cut = _fly("low-hover", duration_s=12.0, **{"sensor.sonar_dropout_start_s": 3.0, "sensor.sonar_dropout_s": 4.0})
    assert base["sonar_errors"] == 0 and base["thesis_pass"]
    # the SRF08 pings every ~70 ms: 4 s of silence are ~57 failed transfers
    assert 40 <= cut["sonar_errors"] <= 70, cut["sonar_errors"]
    assert cut["height_low_static_m"] > 2 * base["height_low_static_m"] and not cut["thesis_pass"]


def test_an_imu_dropout_beyond_the_imu_silent_failsafe_ends_the_flight_and_a_shorter_one_does_not():
    # IMU_SILENT = 3 cycles (firmware/tunables.py): 20 ms without MTData is ridden through, 50 ms is not
    short = _fly("hover", duration_s=6.0, **{"sensor.imu_dropout_start_s": 3.0, "sensor.imu_dropout_s": 0.02})
    long = _fly("hover", duration_s=6.0, **{"sensor.imu_dropout_start_s": 3.0, "sensor.imu_dropout_s": 0.05})
    assert short["imu_missed_frames"] == 2 and "IMU_SILENT" not in short["failsafes"]
    assert short["ground_contact_s"] == 0 and short["roll_static_deg"] < 1.0
    assert long["imu_missed_frames"] == 5 and "IMU_SILENT" in long["failsafes"] and "LATCHED" in long["failsafes"]
    assert long["ground_contact_s"] > 1.0


def test_an_rc_signal_loss_raises_the_rc_failsafe_of_a_stick_flight():
    base = _fly("sticks-hover", duration_s=9.0)
    lost = _fly("sticks-hover", duration_s=9.0, **{"rc_loss.start_s": 6.0, "rc_loss.duration_s": 2.0})
    # both raise RC_LOST at power-on (no frame yet in the first RC_LOST cycles); the loss raises it again
    assert "RC_LOST" in lost["failsafes"]
    assert lost["failsafe_events"] == base["failsafe_events"] + 1
    assert lost["flight_sha256"] != base["flight_sha256"]


def test_parameters_effects_tunables_and_noise_each_change_the_flight():
    base = _fly("hover", duration_s=3.0)
    for inputs in ({"param_scale.m": 1.02}, {"param.VDD": 10.9}, {"effect.com_offset.dx_m": 0.01,
                   "effect.com_offset.dy_m": 0.0}, {"tunable.KD_ROLL": 5.0}, {"sensor.imu_noise_deg": 0.2},
                   {"sensor.ir_noise_mv": 40.0}, {"sensor.sonar_noise_cm": 3.0}):
        other = _fly("hover", duration_s=3.0, **inputs)
        assert other["flight_sha256"] != base["flight_sha256"], inputs
    # heavier: more energy for the same hover
    assert _fly("hover", duration_s=3.0, **{"param_scale.m": 1.05})["energy_j"] > base["energy_j"]
    # noisier IMU: a larger static roll figure (the controller flies on it)
    assert _fly("hover", duration_s=3.0, **{"sensor.imu_noise_deg": 0.3})["roll_static_deg"] > base["roll_static_deg"]


def test_a_combination_the_model_cannot_take_is_an_error_record_not_an_exception():
    text, _ = resolve("hover")
    spec = {"campaign": "t", "index": 4, "seed": 3, "scenario": {"name": "hover", "text": text},
            "params": {"name": None, "text": None}, "effects": [],
            "inputs": {"scenario": "hover", "effect.weak_motor.loss": 0.3}}   # weak_motor needs its motor too
    rec = fly_one(json.dumps(spec))
    assert rec["index"] == 4 and rec["figures"] == {}
    assert rec["error"].startswith("bad input:") and "needs parameter 'motor'" in rec["error"]


def _columns(scenario: str, **inputs):
    return fly_setup(setup(_spec(scenario, **inputs))).columns


def test_an_ir_dropout_leaves_the_adc_no_target_and_with_the_sonar_gone_too_the_height_is_lost():
    # in the 0.5 m hover the MIXER flies on the IR (between Z_IR_MIN 0.2 m and Z_CROSS 0.6 m)
    cols = _columns("hover", duration_s=6.0, **{"sensor.ir_dropout_start_s": 2.0, "sensor.ir_dropout_s": 2.0})
    t, ir = cols["t_s"], cols["height_ir_m"]
    inside, before = (t >= 2.05) & (t < 4.0), (t >= 1.0) & (t < 2.0)
    assert np.all(np.isnan(ir[inside])) and np.count_nonzero(np.isfinite(ir[before])) >= 20
    assert np.count_nonzero(np.isfinite(ir[t >= 4.1])) >= 20          # back after the window
    base = _fly("hover", duration_s=6.0)
    ir_only = _fly("hover", duration_s=6.0, **{"sensor.ir_dropout_start_s": 2.0, "sensor.ir_dropout_s": 2.0})
    both = _fly("hover", duration_s=6.0, **{"sensor.ir_dropout_start_s": 2.0, "sensor.ir_dropout_s": 2.0,
                                          "sensor.sonar_dropout_start_s": 2.0, "sensor.sonar_dropout_s": 2.0})
    # the IR alone: the MIXER takes the SONAR, the hover holds; both: HEIGHT_LOST once more
    assert ir_only["flight_sha256"] != base["flight_sha256"] and ir_only["failsafe_events"] == base["failsafe_events"]
    assert both["failsafe_events"] == base["failsafe_events"] + 1 and "HEIGHT_LOST" in both["failsafes"]


def test_a_varied_wind_pushes_where_its_direction_says_and_a_gust_only_in_its_window():
    calm = _columns("hover", duration_s=4.0)
    left = _columns("hover", duration_s=4.0, **{"wind.force_n": 0.3, "wind.direction_deg": 90.0})
    back = _columns("hover", duration_s=4.0, **{"wind.force_n": 0.3, "wind.direction_deg": 180.0})
    dy, dx = left["y_m"][-1] - calm["y_m"][-1], back["x_m"][-1] - calm["x_m"][-1]
    # 0.3 N on 1 kg, held in place for the first 1 s (hot start): about a t^2 / 2 = 0.15 * 3^2 = 1.35 m
    assert 0.8 < dy < 1.6 and abs(left["x_m"][-1] - calm["x_m"][-1]) < 0.05 * dy, (dx, dy)
    assert 0.8 < -dx < 1.6
    gust = _columns("hover", duration_s=4.0, **{"wind.gust_n": 0.5, "wind.start_s": 3.0, "wind.end_s": 3.5})
    t = gust["t_s"]
    assert np.array_equal(gust["x_m"][t < 3.0], calm["x_m"][t < 3.0])
    assert not np.array_equal(gust["x_m"][t > 3.2], calm["x_m"][t > 3.2])


def test_a_disturbance_torque_is_fought_by_the_attitude_loop_of_its_axis():
    base = _fly("hover", duration_s=5.0)
    roll = _fly("hover", duration_s=5.0, **{"disturbance.roll_nm": 0.01})
    yaw = _fly("hover", duration_s=5.0, **{"disturbance.gust_yaw_nm": 0.01, "disturbance.gust_period_s": 1.0,
                                          "disturbance.start_s": 2.0})
    assert roll["roll_static_deg"] > 5 * base["roll_static_deg"] and not roll["thesis_pass"]
    assert abs(roll["pitch_static_deg"] - base["pitch_static_deg"]) < 0.1
    assert yaw["yaw_static_deg"] > 5 * base["yaw_static_deg"] and abs(yaw["roll_static_deg"] - base["roll_static_deg"]) < 0.1


def test_the_new_inputs_fly_the_same_flight_when_recorded_for_a_capture_as_quadhil_run_row_does():
    from quadhil.campaign.inputs import columns_digest
    from quadhil.run import fly

    inputs = {"duration_s": 3.0, "sensor.ir_dropout_start_s": 1.0, "sensor.ir_dropout_s": 1.0,
              "wind.force_n": 0.2, "wind.direction_deg": 30.0, "disturbance.gust_roll_nm": 0.005}
    st = setup(_spec("hover", **inputs))
    recorded = fly(st.scenario, duration_s=st.duration_s, seed=st.seed, params=st.params, effects=st.effects,
                   configure=st.configure, **st.emulation_kwargs())         # record_devices on: the capture's
    assert recorded.emulation.devices is not None and "ir" in recorded.emulation.devices.streams
    assert columns_digest(recorded.columns) == _fly("hover", **inputs)["flight_sha256"]


def test_a_cut_line_drops_what_completes_in_its_window_and_the_device_runs_on():
    """Both cuts (campaign/inputs.py Cut) hold the window [t0, t1): a UART device's bytes completing
    inside never reach the MCU (counted lost), an analog pin reads 0 V inside; the device is asked
    as before, and what the cut does not override is the device's own."""
    from quadhil.campaign.inputs import AnalogCut, LineCut

    class Pin:                     # an AnalogDevice: v(t) = t / 1000 V, every question counted
        noise_mv = 3.0

        def __init__(self):
            self.asked = 0

        def voltage(self, t):
            self.asked += 1
            return t / 1000

    class Uart:                    # a UartDevice with one byte completing every 10 cycles
        baud = 115200

        def __init__(self):
            self.times = list(range(0, 100, 10))

        def next_tx_time(self):
            return self.times[0] if self.times else None

        def pop_tx(self, t):
            assert t == self.times.pop(0)
            return t & 0xFF

    pin = Pin()
    cut = AnalogCut(pin, 20, 40)
    assert [cut.voltage(t) for t in (19, 20, 39, 40)] == [0.019, 0.0, 0.0, 0.04] and pin.asked == 4
    assert cut.noise_mv == 3.0
    line = LineCut(Uart(), 20, 40)
    got = []
    while (t := line.next_tx_time()) is not None:
        got.append(line.pop_tx(t))
    assert got == [0, 10, 40, 50, 60, 70, 80, 90] and line.lost == 2 and line.baud == 115200
