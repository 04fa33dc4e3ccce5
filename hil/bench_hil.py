"""`quadhil hil`: bench hardware-in-the-loop. The plant and the sensors run on the PC; a board
(real, or `quadhil board`) flies it over two serial links. The firmware is the board's, so this
side has none to choose (no --firmware): `quadhil board --firmware arm|F.elf` runs a binary.

    quadhil hil [SCENARIO] --imu SPEC --pc SPEC [--duration S] [--seed N] [--speed X] [--out DIR]
                [--mavlink CONN] [--tlog F]

- **IMU UART** (`--imu`): the MTi-G model (peripherals/xsens_mtig.py) driven by the plant sends
  genuine MTData frames at 100 Hz with its own byte timing: each of the 17 bytes is written when
  its completion instant comes (~494 us apart, the frame spread over 8 ms as the thesis measured),
  so a pty, which does not pace, carries the real line timing. Bytes the board sends on that line
  (MT configuration messages) reach the model, which answers them.
- **PC link** (`--pc`, 333333 baud, firmware/pclink.py): the board's TELEMETRY frames give its
  motor codes; each set of codes reaches the plant at the instant the board applied it,
  reconstructed as the arrival of the frame's last byte less its line time and the board's
  telemetry preparation time (`--pc-prep-us`, by default firmware/tasks.py TaskConfig.pc_prep_cycles),
  and never before the plant's present. The SONAR (SRF08 model, ranged every 70 ms through its I2C interface) and
  the IR (GP2D12 model, at its own ~38 ms update) readings go to the board in HIL_SENSOR frames
  (hil/hil_sensor.py).
- The plant (plant/model.py, quadhil/emulation.py LazyPlant) advances in real time
  (`--speed`, default 1); the seed gives the sensor models the same random streams as
  `quadhil run` (one SeedSequence child per device).
- Frame accounting: MTData frames sent, their lateness (the write of the last byte against its due
  instant: p50/p99/max), telemetry frames received, cycle-counter gaps (lost frames), CRC errors.
  `--out DIR` writes flight.csv (docs/flight-csv.md: one row per IMU frame, the angles it carried,
  the SONAR/IR readings sent, the board's codes in force, the plant's truth), which `quadhil
  diagnose` reads like any flight, and summary.json.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from hil.hil_sensor import HilSensor, encode as encode_hil
from hil.links import open_link
from hil.pacing import (Pacer, add_priority_argument, add_speed_argument, gc_paused, lateness_stats,
                        raise_priority)
from quadbase.args import ArgumentParser
from quadbase.errors import InputError
from quadbase.timebase import CONTROL_PERIOD_S

SONAR_PERIOD_S = 0.070          # thesis simulator: SONAR 70 ms (facts.md, "Firmware timing")
SONAR_ADDR = 0xE0
DEG = 180.0 / math.pi


class BenchHil:
    def __init__(self, scenario, *, imu_spec: str, pc_spec: str, seed: int = 0, speed: float = 1.0,
                 params=None, effects=None, pc_prep_us: float | None = None, mavlink: str | None = None,
                 mavlink_sysid: int = 1, tlog: str | None = None) -> None:
        from firmware.pclink import PC_BAUD, TELEMETRY_FRAME_LEN, PcLinkStreamDecoder
        from plant.effects import Effects
        from plant.model import initial_state
        from plant.params import load_params
        from quadhil.emulation import DEFAULT_IMU_PHASE_S, device_rngs, make_plant, make_sensors
        from quadhil.run import build_effects
        from quadbase.timebase import TimeBase

        self.tb = tb = TimeBase()
        self.P = P = params if params is not None else load_params()
        fx = effects if effects is not None else build_effects(scenario)
        self.fx = fx if fx is not None else Effects()
        state = initial_state(P, scenario.initial, scenario.initial_height_m)
        wind = scenario.wind.force_n if scenario.wind else None
        dist = scenario.disturbance.torque_nm if scenario.disturbance else None
        self.plant = make_plant(P, self.fx, state, tb, None, wind, dist)
        # the sensors of quadhil run, on the same per-device random streams
        self.imu, self.sonar, self.ir = make_sensors(self.plant, device_rngs(seed), tb, self.fx, DEFAULT_IMU_PHASE_S)
        self.imu_link = open_link(imu_spec, reconnect=True, baud=115_200)
        self.pc_link = open_link(pc_spec, reconnect=True, baud=PC_BAUD)
        self.pc_dec = PcLinkStreamDecoder()
        self.hil_seq = 0
        self.hil_frames_sent = 0
        self.speed = speed
        self.pacer = Pacer(speed=speed, spin_s=0.0)
        self.vdd = float(P.VDD)
        self.codes = (0, 0, 0, 0)
        self.tel_frame_s = TELEMETRY_FRAME_LEN * 10 / PC_BAUD
        if pc_prep_us is None:
            from firmware.tasks import TaskConfig

            self.pc_prep_s = TaskConfig().pc_prep_cycles / tb.mclk_hz
        else:
            self.pc_prep_s = pc_prep_us * 1e-6
        # accounting
        self.frames_sent = 0
        self.frames_unsent = 0              # produced while the IMU link was down
        self._unsent_since = 1 << 62
        self.frame_lateness: list[float] = []
        self.byte_lateness: list[float] = []
        self.telemetry = 0
        self.cycle_gaps = 0
        self.cycles_lost = 0
        self.late_codes = 0
        self._last_cycle: int | None = None
        self.rows: list[tuple] = []
        self.link_events: list[dict] = []
        from peripherals.mtdata_stream import MTDataStreamDecoder

        self._mt = MTDataStreamDecoder()          # what went out on the IMU line, frame by frame
        self._sent_times: list[int] = []
        self.code_history: list[tuple[int, tuple]] = [(0, (0, 0, 0, 0))]   # (t_apply, codes)
        self.sonar_samples: list[tuple[int, int]] = []                      # (t_ping, cm)
        self.ir_samples: list[tuple[int, int]] = []                         # (t, mV)
        self._t_ping = 0
        self.code_apply_lag_s: list[float] = []
        self.bridge = None
        self._param_client = None
        if mavlink:
            from hil.mavlink import TelemetrySnapshots, pc_param_bridge

            self.bridge, self._param_client = pc_param_bridge(mavlink, sysid=mavlink_sysid, tlog=tlog)
            self._tel_snapshots = TelemetrySnapshots()
        self._last_tel = None

    # ---------------------------------------------------------------- sensors
    def _sonar_events(self, t_end: int):
        """(t, action) of the SRF08 schedule: ranging command, then the echo read 65 ms later."""
        from peripherals.srf08 import ranging_time_s

        period = self.tb.cycles(SONAR_PERIOD_S)
        wait = self.tb.cycles(ranging_time_s(self.sonar.range_register)) + self.tb.cycles_us(200)
        t = self.tb.cycles(0.005)
        while t < t_end:
            yield t, "ping"
            yield t + wait, "read"
            t += period

    def _sonar_ping(self, t: int) -> None:
        s = self.sonar
        s.i2c_start(t)
        s.i2c_address(t, SONAR_ADDR)
        s.i2c_write(t, 0)
        s.i2c_write(t, 0x51)          # range, result in cm
        s.i2c_stop(t)

    def _sonar_read(self, t: int) -> int | None:
        s = self.sonar
        s.i2c_start(t)
        ok = s.i2c_address(t, SONAR_ADDR) and s.i2c_write(t, 2)
        s.i2c_stop(t)
        if not ok:
            return None
        s.i2c_start(t)
        if not s.i2c_address(t, SONAR_ADDR | 1):
            s.i2c_stop(t)
            return None
        hi = s.i2c_read(t, True)
        lo = s.i2c_read(t, False)
        s.i2c_stop(t)
        return hi << 8 | lo

    def _send_hil(self, t: int, sonar_cm: int | None, ir_mv: int | None) -> None:
        msg = HilSensor(self.hil_seq, int(t * 1_000_000 // self.tb.mclk_hz), sonar_cm, ir_mv)
        self.hil_seq = (self.hil_seq + 1) & 0xFFFF
        self.hil_frames_sent += 1
        self.pc_link.write(encode_hil(msg))

    # ---------------------------------------------------------------- telemetry
    def _read_pc(self, t: int) -> None:
        data = self.pc_link.read(0)
        if not data:
            return
        now_s = t / self.tb.mclk_hz
        frames = self._param_client.feed(data) if self._param_client is not None else None
        if frames is None:
            from firmware.pclink import T_TELEMETRY

            frames = [f for f in self.pc_dec.feed(data) if f.type == T_TELEMETRY]
        else:
            self.pc_dec.feed(data)   # for the byte accounting
        for f in frames:
            self.telemetry += 1
            if self._last_cycle is not None and f.cycle != (self._last_cycle + 1) & 0xFFFFFFFF:
                self.cycle_gaps += 1
                self.cycles_lost += (f.cycle - self._last_cycle - 1) & 0xFFFFFFFF
            self._last_cycle = f.cycle
            codes = (f.code1, f.code2, f.code3, f.code4)
            # the board applied these at ctrl end; its telemetry then took prep + line time
            t_apply = t - self.tb.cycles(self.tel_frame_s + self.pc_prep_s)
            if t_apply < self.plant.t_c:
                self.late_codes += 1
                t_apply = self.plant.t_c
            self.code_apply_lag_s.append((t - t_apply) / self.tb.mclk_hz)
            if codes != self.codes:
                self.codes = codes
                self.code_history.append((t_apply, codes))
                self.plant.set_volts(t_apply, tuple(self.vdd * c / 255.0 for c in codes))
            self._last_tel = f
        if self.bridge is not None and self._last_tel is not None:
            self.bridge.update(self._tel_snapshots.snapshot(now_s, self._last_tel))

    # ---------------------------------------------------------------- loop
    def _poll_links(self, t: int) -> None:
        for name, link in (("imu", self.imu_link), ("pc", self.pc_link)):
            if link.lost_events:
                for t_ns, event, detail in link.take_events():
                    self.link_events.append({"t_s": t / self.tb.mclk_hz, "link": name, "event": event,
                                             "detail": detail})
                    print(f"hil: {name} {event}: {detail}", file=sys.stderr, flush=True)
        self._read_pc(t)
        back = self.imu_link.read(0)
        for b in back:
            self.imu.rx(t, b)
        if self._param_client is not None:
            out = self._param_client.take_outgoing()
            if out:
                self.pc_link.write(out)

    def run(self, duration_s: float) -> dict:
        """Sleep in select() until the next device event is due or the board sends something."""
        tb = self.tb
        hz = tb.mclk_hz
        t_end = tb.cycles(duration_s)
        sonar_ev = self._sonar_events(t_end + tb.cycles(1.0))
        next_sonar = next(sonar_ev)
        self.pacer.start(0.0)
        t_last = 0
        wall0 = time.perf_counter()
        while True:
            t_imu = self.imu.next_tx_time()
            t_ir = self.ir.next_event_time()
            t = min(x for x in (t_imu, t_ir, next_sonar[0]) if x is not None)
            if t > t_end:
                break
            fds = [x for x in (self.pc_link.fileno(), self.imu_link.fileno()) if x is not None]
            if self.pacer.wait_io(t / hz, fds):
                # the board sent something before the next event: take it at the present instant
                t_now = min(max(tb.cycles(self.pacer.virtual_now()), t_last), t)
                self._poll_links(t_now)
                t_last = t_now
                if self.pacer.realtime:
                    continue
            t_last = t
            if t == t_imu:
                byte = self.imu.pop_tx(t)
                if not self.imu_link.write(bytes([byte])):
                    self._unsent_since = min(self._unsent_since, len(self._sent_times))
                late = self.pacer.clock() - self.pacer.target(t / hz) if self.pacer.realtime else 0.0
                self.byte_lateness.append(late)
                self._sent_times.append(t)
                for f in self._mt.feed(bytes([byte])):
                    # an MTData frame just completed (the model's acks and errors are not frames):
                    # its lateness is its last byte's; its row is the plant at the preamble's
                    # completion, the instant the MTi-G sampled
                    if self._unsent_since < f.offset:
                        self._unsent_since = 1 << 62          # it was a byte of something else
                    if self._unsent_since <= f.offset + 16:
                        # a byte of it could not be written (the link was down): not sent
                        self.frames_unsent += 1
                        self._unsent_since = 1 << 62
                    else:
                        self.frames_sent += 1
                        self.frame_lateness.append(self.byte_lateness[f.offset + 16])
                    t_pre = self._sent_times[f.offset]
                    tr = self.plant.at(t_pre)
                    self.rows.append((t_pre / hz, f.roll_deg, f.pitch_deg, f.yaw_deg, tr.x_m, tr.y_m, tr.z_m,
                                      tr.roll_rad * DEG, tr.pitch_rad * DEG, tr.yaw_rad * DEG, *tr.omega_rad_s))
            elif t == t_ir:
                self.ir.tick(t)
                mv = int(round(self.ir.voltage(t) * 1000))
                self.ir_samples.append((t, mv))
                self._send_hil(t, None, mv)
            elif t == next_sonar[0]:
                if next_sonar[1] == "ping":
                    self._sonar_ping(t)
                    self._t_ping = t
                else:
                    cm = self._sonar_read(t)
                    if cm is not None:
                        self.sonar_samples.append((self._t_ping, cm))
                        self._send_hil(t, cm, None)
                next_sonar = next(sonar_ev)
            if not self.pacer.realtime or self.imu_link.lost_events or self.pc_link.lost_events:
                self._poll_links(t)
        self.wall_s = time.perf_counter() - wall0
        for f in self._mt.finish():
            # a frame the streaming decoder held to the end (to rule out an overlapping one)
            self.frames_sent += 1
            self.frame_lateness.append(self.byte_lateness[f.offset + 16])
            t_pre = self._sent_times[f.offset]
            tr = self.plant.at(t_pre)
            self.rows.append((t_pre / self.tb.mclk_hz, f.roll_deg, f.pitch_deg, f.yaw_deg, tr.x_m, tr.y_m, tr.z_m,
                              tr.roll_rad * DEG, tr.pitch_rad * DEG, tr.yaw_rad * DEG, *tr.omega_rad_s))
        # what is still on its way: give the board's last telemetry a moment to arrive
        t_drain = time.monotonic() + 0.05
        while time.monotonic() < t_drain:
            self._read_pc(t_end)
            time.sleep(0.005)
        return self.report(duration_s)

    def report(self, duration_s: float) -> dict:
        st = self.pc_dec.stats
        return {
            "duration_s": duration_s,
            "wall_s": round(self.wall_s, 3),
            "speed": self.speed,
            "mtdata_frames_sent": self.frames_sent,
            "mtdata_frames_unsent": self.frames_unsent,
            "frame_lateness": lateness_stats(self.frame_lateness),
            # frames whose last byte left later than this many ms (5 ms late: the firmware's 15 ms
            # IMU watchdog can cut the frame; 30 ms: its IMU-silent failsafe can act)
            "frames_later_than_ms": {str(ms): int(sum(1 for x in self.frame_lateness if x > ms / 1e3))
                                     for ms in (1, 5, 15, 30)},
            "byte_lateness": lateness_stats(self.byte_lateness),
            "telemetry_frames": self.telemetry,
            "telemetry_cycle_gaps": self.cycle_gaps,
            "telemetry_cycles_lost": self.cycles_lost,
            "pc_link": {"bytes": st["bytes"], "discarded": st["discarded"], "by_type": st["by_type"]},
            "hil_sensor_frames_sent": self.hil_frames_sent,
            "late_codes": self.late_codes,
            "pacing": self.pacer.stats(),
            "links": {"imu": self.imu_link.counters(), "pc": self.pc_link.counters()},
            "link_events": self.link_events,
            **({"mavlink": dict(self.bridge.stats)} if self.bridge is not None else {}),
        }

    def columns(self) -> dict[str, np.ndarray]:
        """The run as a flight CSV (docs/flight-csv.md): one row per MTData frame sent, stamped
        with its sampling instant; the angles the frame carried; the SONAR reading whose ping and
        the IR sample that fall in the row's interval (slant distances, m); the codes in force at
        the row's midpoint (the board's, as applied to the plant); the plant's truth."""
        from peripherals.sharp_ir import distance_for_voltage_cm

        names = ("t_s", "roll_deg", "pitch_deg", "yaw_deg", "x_m", "y_m", "z_m", "roll_true_deg",
                 "pitch_true_deg", "yaw_true_deg", "omega_1_rad_s", "omega_2_rad_s", "omega_3_rad_s",
                 "omega_4_rad_s")
        cols = {n: np.array([r[i] for r in self.rows], dtype=np.float64) for i, n in enumerate(names)}
        t = cols["t_s"]
        n = len(t)
        hz = self.tb.mclk_hz
        sonar = np.full(n, np.nan)
        ir = np.full(n, np.nan)
        for arr, samples, conv in ((sonar, self.sonar_samples, lambda cm: cm / 100.0 if cm > 0 else np.nan),
                                   (ir, self.ir_samples, lambda mv: distance_for_voltage_cm(mv) / 100.0)):
            for ts, v in samples:
                i = int(np.searchsorted(t, ts / hz, side="right")) - 1
                if 0 <= i < n:
                    arr[i] = conv(v)
        cols["height_sonar_m"] = sonar
        cols["height_ir_m"] = ir
        th = np.array([c[0] for c in self.code_history]) / hz
        codes = np.array([c[1] for c in self.code_history], dtype=np.float64)
        idx = np.searchsorted(th, t + CONTROL_PERIOD_S / 2, side="right") - 1
        for k in range(4):
            cols[f"code_{k + 1}"] = codes[np.clip(idx, 0, None), k]
        cols["vdd_v"] = np.full(n, self.vdd)
        order = ("t_s", "roll_deg", "pitch_deg", "yaw_deg", "height_sonar_m", "height_ir_m", "code_1", "code_2",
                 "code_3", "code_4", "vdd_v") + names[4:]
        return {k: cols[k] for k in order}

    def close(self) -> None:
        self.imu_link.close()
        self.pc_link.close()
        if self.bridge is not None:
            self.bridge.close()


def hil_main(argv: list[str]) -> int:
    ap = ArgumentParser(prog="quadhil hil", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="default",
                    help="a shipped scenario (quadhil run --list) or a scenario .toml file; default: default")
    ap.add_argument("--imu", required=True, help="the board's IMU UART: /dev/ttyUSB0:115200, a pty path, tcp:...")
    ap.add_argument("--pc", required=True, help="the board's PC link: /dev/ttyUSB1:333333, a pty path, tcp:...")
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help="seconds to fly (default: the scenario's)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the simulated sensors' noise; default 0")
    ap.add_argument("--pc-prep-us", type=float, default=None,
                    help="board's time from applying the codes to the first telemetry byte (us; default the "
                         "task model's, the shipped binary's measured 177: bench/bench_arm.py --calibrate)")
    ap.add_argument("--out", default=None, help="directory for flight.csv and summary.json")
    ap.add_argument("--effect", action="append", default=[], metavar="NAME:k=v,...",
                    help="a model effect in the simulated vehicle (docs/effects.md), e.g. weak_motor:motor=2,loss=0.2")
    ap.add_argument("--effects-file", metavar="F.toml", help="effects from a TOML file")
    ap.add_argument("--params", metavar="P.toml", help="parameter set (default plant/data/thesis.toml)")
    add_speed_argument(ap, default=1.0)
    add_priority_argument(ap)
    from hil.mavlink import add_mavlink_arguments

    add_mavlink_arguments(ap)
    a = ap.parse_args(argv)
    if a.speed is not None and a.speed < 0:
        raise InputError(f"--speed {a.speed:g}: expected >= 0")
    from quadhil.scenario import load_scenario

    scenario = load_scenario(a.scenario)
    duration = scenario.duration_s if a.duration is None else a.duration
    from plant.params import load_params
    from quadhil.run import build_effects

    effects = build_effects(scenario, a.effect, a.effects_file)
    params = load_params(a.params) if a.params else None
    out = Path(a.out) if a.out else None
    if out is not None:
        # before the session, not after it: a bench run is not repeated for a typo in --out
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the output directory: {exc.strerror}", where=str(out)) from None
    bench = BenchHil(scenario, imu_spec=a.imu, pc_spec=a.pc, seed=a.seed, speed=a.speed, pc_prep_us=a.pc_prep_us,
                     params=params, effects=effects, mavlink=a.mavlink, mavlink_sysid=a.mavlink_sysid, tlog=a.tlog)
    from hil.links import link_line

    for name, link in (("imu", bench.imu_link), ("pc", bench.pc_link)):
        print(link_line(name, link), flush=True)       # first: a pty's path, for the peer
    prio = raise_priority(a.priority) if bench.pacer.realtime else "none"
    try:
        with gc_paused():
            rep = bench.run(duration)
        rep["priority"] = prio
    finally:
        bench.close()
    if out is not None:
        from quadbase.tables import write_table

        write_table(out / "flight.csv", bench.columns())
        (out / "summary.json").write_text(json.dumps(rep, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    fl = rep["frame_lateness"]
    print(f"hil: {rep['mtdata_frames_sent']} MTData frames sent (lateness p99 {fl.get('lateness_p99_ms', 0)} ms, "
          f"max {fl.get('lateness_max_ms', 0)} ms), {rep['telemetry_frames']} telemetry frames, "
          f"{rep['telemetry_cycles_lost']} lost, {sum(rep['pc_link']['discarded'].values())} bytes discarded",
          file=sys.stderr)
    return 0
