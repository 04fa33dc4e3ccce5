"""`quadhil replay FILE`: feed a capture's input streams into the emulated firmware and compare
its outputs with the recorded telemetry.

    quadhil replay FILE [--json] [--report OUT.json] [--max-seconds S]

Inputs fed to a fresh board running the firmware (firmware/flight_board.py):
- the IMU stream (`imu`, to_board): every byte at its recorded completion time (MCLK captures
  carry one time per byte; host-clock captures are mapped to MCLK from their first byte, each
  chunk's bytes laid back to back at the line rate ending at the chunk's stamp; raw dumps use the
  rebuilt 100 Hz frame times);
- the PC-link commands (`pc`, to_board), at their recorded times, so parameter changes replay;
- the inputs that do not travel on a UART, taken from the recorded TELEMETRY frames, where the
  firmware reported what it read each cycle: the SRF08 echo (a register-exact SRF08 whose
  ranging result is the recorded one and which NACKs in the cycles the telemetry reports a
  SONAR error, hil/hil_devices.py), the IR ADC code (a pin at the middle of
  that code's voltage step), the RC pulse widths (through the firmware's reference input, which
  turns them back into the same pulse widths) and the over-current alarm bits.

Outputs compared: the board's PC-link bytes against the recorded `pc` from_board stream. If
bytes and byte times are equal the replay is bit-identical (what a capture made by the emulator
gives). Otherwise the TELEMETRY frames are compared field by field: the first divergence (frame,
cycle, field, recorded and replayed values) and, per field, how many frames differ, the largest
and the mean absolute difference. A damaged or truncated capture replays to its end; the damage
is reported.

`--firmware arm|F.elf` replays on a binary on the emulated STR730 instead (docs/arm.md): a capture
of the task model replayed on the binary (or the other way round) cannot be bit-identical, since
each program measures its own phase times and sends its bytes at its own instants; it passes when
every telemetry field of every frame is equal but those self-timed ones (`controller_identical`).
The binary reads its references from the RC receiver's pulses, so the capture must hold them
(device streams rc1..rc5: a flight through the receiver, e.g. `quadhil run sticks-hover`).

Exit status: 0 identical (replayed on the other firmware: controller-identical), 1 the outputs
differ (or nothing to compare), 2 bad input.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from hil.capture import CLOCK_MCLK, FIRMWARE_BINARY, Capture, read_capture
from quadbase.args import ArgumentParser, seconds
from quadbase.errors import InputError

BITS_PER_BYTE_8N1 = 10
SELF_TIMED = ("t_acq_us", "t_ctrl_us", "t_pc_us")   # telemetry fields the MCU measures of itself
TAIL_S = 0.05                    # run this long past the last recorded byte


@dataclass
class ReplayResult:
    identical: bool
    compared_frames: int
    recorded_frames: int
    replayed_frames: int
    first_divergence: dict | None
    field_stats: dict
    damage: dict
    notes: list[str] = field(default_factory=list)
    counters: dict = field(default_factory=dict)
    bytes_equal: bool = False
    times_equal: bool = False
    # every telemetry field of every frame equal but the phase times the MCU measures of itself
    # (SELF_TIMED): what a replay on the other firmware (binary against task model) can show
    controller_identical: bool = False
    cross: bool = False                  # replayed on another firmware than the recording's
    recorded: list = field(default_factory=list, repr=False)     # TELEMETRY frames (firmware.pclink.PcFrame)
    replayed: list = field(default_factory=list, repr=False)

    def to_dict(self) -> dict:
        return {
            "identical": self.identical, "bytes_equal": self.bytes_equal, "times_equal": self.times_equal,
            "compared_frames": self.compared_frames, "recorded_frames": self.recorded_frames,
            "replayed_frames": self.replayed_frames, "first_divergence": self.first_divergence,
            "field_stats": self.field_stats, "damage": self.damage, "notes": self.notes,
            "counters": self.counters, "controller_identical": self.controller_identical, "cross": self.cross,
        }

    @property
    def ok(self) -> bool:
        """Identical; or, replayed on the other firmware, identical but the self-timed fields."""
        return self.identical or (self.cross and self.controller_identical)


def _to_mclk(cap: Capture, mclk_hz: int, baud_of) -> list:
    """[(stream, direction, bytes, per-byte MCLK times)] for every record of the capture."""
    out = []
    if cap.clock == CLOCK_MCLK:
        scale = mclk_hz / cap.header.get("mclk_hz", mclk_hz)
        end: dict[tuple, int] = {}
        for r in cap.records:
            ts = r.byte_times()
            # the line delivers one stream's bytes in order: a record that passes its CRC but
            # goes back in time was not written by a clock, and replay cannot place its bytes
            key = (r.stream, r.direction)
            if ts and ts[0] < 0:
                raise InputError(f"the {r.stream} {r.direction} bytes of the record at byte offset {r.offset} "
                                 f"are stamped before power-on (t = {ts[0]})", where=cap.path)
            if ts and (ts[0] < end.get(key, ts[0]) or any(b < a for a, b in zip(ts, ts[1:]))):
                raise InputError(f"the {r.stream} {r.direction} bytes of the record at byte offset {r.offset} "
                                 "go back in time: replay cannot place them", where=cap.path)
            if ts:
                end[key] = ts[-1]
            out.append((r.stream, r.direction, r.data, [int(round(t * scale)) for t in ts] if scale != 1 else ts))
        return out
    # host ns or rebuilt times: relative to the first record, plus the IMU's power-on phase
    t0 = min((r.t for r in cap.records), default=0)
    phase = int(0.001 * mclk_hz)
    last: dict[tuple, int] = {}
    for r in cap.records:
        tb = int(round(mclk_hz * BITS_PER_BYTE_8N1 / baud_of(r.stream)))
        end = phase + int(round((r.t - t0) * mclk_hz / 1e9))
        if cap.raw:
            start = end + tb                       # a rebuilt frame time: the preamble completes then
            ts = [start + i * tb for i in range(len(r.data))]
        else:
            ts = [end - (len(r.data) - 1 - i) * tb for i in range(len(r.data))]   # read() returned at end
        key = (r.stream, r.direction)
        floor = last.get(key, -tb) + tb
        if ts and ts[0] < floor:
            shift = floor - ts[0]
            ts = [t + shift for t in ts]
        if ts:
            last[key] = ts[-1]
        out.append((r.stream, r.direction, r.data, ts))
    return out


def _task_config(task: dict) -> "TaskConfig | None":
    """The recorded task timing, or None when a key or a value is none this firmware takes:
    each value of its field's type (a whole number where the default is one), finite, not
    negative, and the period and the sensor cadences above 0 (they divide)."""
    from firmware.tasks import TaskConfig
    from quadbase.timebase import DEFAULT_TIMEBASE

    task = dict(task)
    us = task.pop("pc_prep_us", None)      # a capture from before the cost was kept in MCLK cycles
    if us is not None and "pc_prep_cycles" not in task:
        if isinstance(us, bool) or not isinstance(us, (int, float)) or not math.isfinite(us) or us < 0:
            return None
        task["pc_prep_cycles"] = DEFAULT_TIMEBASE.cycles_us(us)
    defaults = TaskConfig()
    for key, value in task.items():
        if not hasattr(defaults, key):
            return None
        d = getattr(defaults, key)
        if isinstance(d, bool) or isinstance(value, bool):
            if not (isinstance(d, bool) and isinstance(value, bool)):
                return None
            continue
        if value is None and key in ("ctrl_cost_cycles", "ctrl_cost_ms"):   # the two ways of giving the cost
            continue
        whole = isinstance(d, int) or key == "ctrl_cost_cycles"
        if not isinstance(value, int if whole else (int, float)) or not math.isfinite(value) or value < 0:
            return None
        if key in ("period_ms", "sonar_every", "ir_every", "rc_tick_hz") and value == 0:
            return None
    try:
        return TaskConfig(**task)
    except TypeError:
        return None


def _telemetry(data: bytes):
    from firmware.pclink import T_TELEMETRY, PcLinkStreamDecoder

    dec = PcLinkStreamDecoder()
    frames = dec.feed(data) + dec.finish()
    return [f for f in frames if f.type == T_TELEMETRY], frames, dec.stats


def replay(cap: Capture, *, max_seconds: float | None = None, firmware: str | None = None) -> ReplayResult:
    """The capture's inputs into the task model, or with `firmware` ("arm": the shipped ELF, or
    an ELF's path) into that binary on the emulated STR730, and the outputs compared."""
    from firmware import pins
    from firmware.flight_board import flight_board
    from peripherals.bus import RcPulseFeed
    from firmware.pclink import PC_BAUD
    from firmware.tasks import TaskConfig
    from hil.device_log import Divergence, PlaybackAnalog, PlaybackI2c, PlaybackPin, device_streams_of
    from hil.hil_devices import FedAnalog, FedSrf08, Sequence, code_to_volts
    from hil.uart_bridge import TimedBytes

    mclk_hz = int(cap.header.get("mclk_hz", 32_000_000)) if cap.clock == CLOCK_MCLK else 32_000_000
    notes: list[str] = []
    if cap.clock != CLOCK_MCLK:
        notes.append(f"capture clock {cap.clock!r}: times mapped to MCLK from the first record; "
                     "bit identity is not expected")

    def baud_of(stream: str) -> int:
        b = cap.streams.get(stream, {}).get("baud")
        return int(b) if b else (PC_BAUD if stream == "pc" else 115_200)

    streams: dict[tuple, tuple[bytearray, list]] = {}
    for stream, direction, data, ts in _to_mclk(cap, mclk_hz, baud_of):
        buf, times = streams.setdefault((stream, direction), (bytearray(), []))
        buf += data
        times += ts
    imu_in = streams.get(("imu", "to_board"), (bytearray(), []))
    pc_in = streams.get(("pc", "to_board"), (bytearray(), []))
    pc_out = streams.get(("pc", "from_board"), (bytearray(), []))
    if not imu_in[0]:
        notes.append("no IMU input stream in the capture")
    rec_tel, rec_frames, rec_stats = _telemetry(bytes(pc_out[0]))
    if rec_stats["discarded"] and sum(rec_stats["discarded"].values()):
        notes.append(f"recorded PC link: {sum(rec_stats['discarded'].values())} bytes not in valid frames "
                     f"({ {k: v for k, v in rec_stats['discarded'].items() if v} })")

    # inputs that are not on a UART, as the firmware recorded them each cycle
    def st(f, shift):
        return (f.status >> shift) & 3

    sonar_vals = [f.sonar_cm for f in rec_tel if st(f, 2) == 1]
    ir_volts = [code_to_volts(f.ir_code) for f in rec_tel if st(f, 4) != 0]
    rc_seq = [((f.rc3_us, f.rc1_us, f.rc2_us, f.rc4_us, f.rc5_us), st(f, 6)) for f in rec_tel]
    oc_bits = [f.oc_alarm for f in rec_tel]

    # the device side as recorded (capture format 2): every input placed where it was taken
    try:
        # a stream with no item: that device was not attached in the session (a HIL board's
        # current sense), and is not attached here either
        devs = {k: v for k, v in device_streams_of(cap).items() if v.items}
    except ValueError as exc:
        devs = {}
        notes.append(f"device streams unreadable ({exc}): inputs taken from the telemetry instead")
    recorded_on_binary = (cap.header.get("meta") or {}).get("firmware") == FIRMWARE_BINARY
    if devs and recorded_on_binary and not firmware:
        # a binary's session: its device streams hold the instants its own code asked at, not
        # the task model's; this replay runs the task model, so it takes the readings the
        # binary reported (the telemetry), one controller fed the same numbers
        devs = {}
        notes.append("a binary's capture: the task model is fed the readings the binary's telemetry "
                     "reports, not its device streams (their instants are the binary's own)")
    div = Divergence(check_times=recorded_on_binary == bool(firmware))
    task = (cap.header.get("meta") or {}).get("task_config")
    cfg = _task_config(task) if isinstance(task, dict) else TaskConfig()
    if cfg is None:
        cfg = TaskConfig()
        notes.append(f"the capture's task_config {task!r} is not this firmware's: replayed with the defaults")
    machine = None
    if firmware:
        # the binary reads its references from the RC receiver's pulses, as on the board: the
        # capture must hold them (a flight through the RC receiver); a reference-driven task-model
        # flight fed its references past the timers, and no pulse of it exists to replay
        if not all(f"rc{i}" in devs for i in range(1, 6)):
            raise InputError("the binary reads its references from the RC receiver's pulses, and this capture "
                             "holds no rc1..rc5 device streams (a flight fed its references past the receiver, "
                             "or a format-1 capture): replay it on the task model, or record a flight through "
                             "the RC receiver (e.g. quadhil run sticks-hover)")
        from firmware.arm_machine import ArmMachine
        from firmware.str730_board import Board

        b = Board(mclk_hz)
        machine = ArmMachine(b, None if firmware == "arm" else firmware)
        if not recorded_on_binary:
            notes.append(f"a task model's capture replayed on the binary {machine.elf.name}: t_acq_us, t_ctrl_us "
                         "and t_pc_us are the binary's own measured phase times, and its byte times its own")
    else:
        b = flight_board(mclk_hz, config=cfg)
    b.attach_imu(TimedBytes(bytes(imu_in[0]), list(imu_in[1])))
    b.attach_pc(TimedBytes(bytes(pc_in[0]), list(pc_in[1])))
    if "sonar" in devs:
        b.attach_sonar(PlaybackI2c(devs["sonar"], div, cfg.sonar_address))
    else:
        sonar = FedSrf08(timebase=b.tb)
        if sonar_vals:
            sonar.read_source = Sequence(sonar_vals)
        failed = {k for k, f in enumerate(rec_tel) if st(f, 2) == 2}
        if failed and b.firmware is not None:
            # the cycles whose SONAR turn failed in the recording (a HIL board's SRF08 silent
            # before its first HIL_SENSOR reading or gone stale, an unplugged one): the device
            # NACKs its address again in those cycles (the k-th frame is cycle record k, as
            # the other telemetry-fed inputs go in the order it reports them)
            acq = b.firmware.acq
            sonar.silent_at = lambda t: acq.rec is not None and acq.rec.k in failed
        b.attach_sonar(sonar)
    if "ir" in devs:
        b.attach_ir(PlaybackAnalog(devs["ir"], div))
    else:
        b.attach_ir(FedAnalog(Sequence(ir_volts) if ir_volts else (lambda t: 0.0)))
    for i in range(1, 5):
        if f"isense{i}" in devs:
            b.attach_current_sense(i, PlaybackAnalog(devs[f"isense{i}"], div))
        if f"oc{i}" in devs:
            b.attach_oc_alarm(i, PlaybackPin(devs[f"oc{i}"]))
        else:
            seq = Sequence([(x >> (i - 1)) & 1 for x in oc_bits]) if oc_bits else (lambda t: 0)
            b.attach_oc_alarm(i, (lambda s: (lambda t: bool(s(t))))(seq))
    fw = b.firmware
    if all(f"rc{i}" in devs for i in range(1, 6)):
        for i in range(1, 6):
            b.attach_rc(i, PlaybackPin(devs[f"rc{i}"]))          # the receiver's edges, in time
    elif rc_seq and fw is not None:
        # the recorded pulse widths go in exactly where the timers' captures would (the
        # earlier path through float references could round a pulse by 1 us)
        fw.attach_feed(RcPulseFeed(Sequence(rc_seq)))
    else:
        notes.append("no recorded telemetry: RC, SONAR and IR inputs are absent")
    if not devs and rec_tel:
        gaps = _dropped_cycles(pc_out[1], rec_frames, mclk_hz, cfg.period_ms)
        why = (f"the telemetry shows {gaps} dropped cycle(s), so they will shift: replay cannot be exact"
               if gaps else "exact only while no cycle is dropped (none is seen here)")
        notes.append("no device streams (a format-1 capture, or recorded without them): SONAR, IR and "
                     f"over-current inputs are taken from the telemetry in the order it reports them, {why}")

    last = max([t[-1] for _, t in (imu_in, pc_in, pc_out) if t] or [0])
    # up to the last recorded byte (what the recording could see), a little more when there is no
    # recorded output to end on
    t_end = last + (1 if pc_out[1] else b.tb.cycles(TAIL_S))
    cross = recorded_on_binary != bool(firmware)
    if cross and pc_out[1]:
        # the other firmware sends the recording's last frame at its own instant, which may be
        # after the recording's (a paced board's capture stamps its bytes as it hands them
        # over): one cycle more, its frames past the recording's count not compared
        t_end += b.tb.cycles_ms(cfg.period_ms)
    if max_seconds is not None:
        t_end = min(t_end, b.tb.cycles(max_seconds))
    b.run_until(t_end)
    counters = b.counters()
    if machine is not None:
        counters.update(machine.counters())
        if machine.fault is not None:
            notes.append(str(machine.fault))
            counters["firmware_fault"] = str(machine.fault)

    log = b.uart_log[pins.PC_UART]
    out_bytes = bytes(log.tx_bytes)
    out_times = list(log.tx_t)
    rep_tel, _, _ = _telemetry(out_bytes)
    # compare up to the end of the last complete recorded frame: a recording may stop mid-frame
    # (the board hands a frame's bytes to the line ahead of their time, and a kill -9 can land
    # in between), and the inputs of that cycle are not in any complete telemetry frame
    from firmware.pclink import CRC_LEN, HEADER_LEN, PAYLOAD_LEN

    def frame_end(f) -> int:
        return f.offset + HEADER_LEN + PAYLOAD_LEN[f.type] + CRC_LEN

    n_out = len(pc_out[0])
    if max_seconds is not None and t_end < last:
        # --max-seconds: the recording is compared only as far as the replay went, its frames
        # that ended by t_end (a frame is complete when its last byte is on the line)
        n_out = sum(1 for t in pc_out[1] if t <= t_end)
        n_all = len(rec_tel)
        kept = [f for f in rec_frames if frame_end(f) <= n_out]
        rec_tel = [f for f in rec_tel if frame_end(f) <= n_out]
        rep_tel = rep_tel[:len(rec_tel)]
        notes.append(f"--max-seconds {max_seconds:g}: the first {max_seconds:g} s replayed and compared "
                     f"({len(rec_tel)} of the recording's {n_all} telemetry frames)")
        rec_frames = kept
    n_rec = max((frame_end(f) for f in rec_frames), default=0)
    if n_out > n_rec:
        notes.append(f"the last {n_out - n_rec} recorded PC-link bytes are not a complete "
                     "frame (the recording ended mid-frame): not compared")
        if len(rep_tel) == len(rec_tel) + 1:
            rep_tel = rep_tel[:-1]       # the frame the recording cut off, which the replay completed
    if cross and len(rep_tel) > len(rec_tel):
        notes.append(f"{len(rep_tel) - len(rec_tel)} replayed frame(s) after the recording's last: not compared")
        rep_tel = rep_tel[:len(rec_tel)]
    bytes_equal = n_rec > 0 and out_bytes[:n_rec] == bytes(pc_out[0][:n_rec])
    times_equal = bytes_equal and out_times[:n_rec] == list(pc_out[1][:n_rec])
    identical = bytes_equal and times_equal and cap.damage.ok
    first, stats = _compare(rec_tel, rep_tel)
    if div.first is not None:
        d = div.first
        notes.append(f"input {d['stream']} #{d['index']} at t = {d['t']}: {d['what']} "
                     "(the replay had diverged before it)")
    if n_rec == 0:
        notes.append("no recorded PC-link output to compare with")
    if not cap.damage.ok:
        notes.append("capture damaged: " + cap.damage.describe())
    return ReplayResult(
        identical=identical, compared_frames=min(len(rec_tel), len(rep_tel)), recorded_frames=len(rec_tel),
        replayed_frames=len(rep_tel), first_divergence=first, field_stats=stats, damage=cap.damage.summary(),
        notes=notes, counters=counters, bytes_equal=bytes_equal, times_equal=times_equal,
        controller_identical=(len(rec_tel) == len(rep_tel) > 0 and set(stats) <= set(SELF_TIMED)
                              and div.first is None and cap.damage.ok),
        cross=cross, recorded=rec_tel, replayed=rep_tel)


def _dropped_cycles(out_times: list, frames: list, mclk_hz: int, period_ms: float) -> int:
    """Cycles with no telemetry frame between two that have one: first-byte gaps of 1.5
    periods or more, counted in periods (a control overtaken by the next frame sends none)."""
    from firmware.pclink import T_TELEMETRY

    starts = [out_times[f.offset] for f in frames if f.type == T_TELEMETRY and f.offset < len(out_times)]
    period = mclk_hz * period_ms / 1000.0
    return sum(max(0, round((b - a) / period) - 1) for a, b in zip(starts, starts[1:]) if b - a >= 1.5 * period)


def _compare(rec: list, rep: list) -> tuple[dict | None, dict]:
    from firmware.pclink import TELEMETRY_NAMES

    n = min(len(rec), len(rep))
    first = None
    stats: dict[str, dict] = {}
    if n == 0:
        return None, stats
    a = np.array([[f.fields[k] for k in TELEMETRY_NAMES] for f in rec[:n]], dtype=np.float64)
    b = np.array([[f.fields[k] for k in TELEMETRY_NAMES] for f in rep[:n]], dtype=np.float64)
    diff = b - a
    bad = diff != 0
    if bad.any():
        rows = np.flatnonzero(bad.any(axis=1))
        i = int(rows[0])
        j = int(np.flatnonzero(bad[i])[0])
        name = TELEMETRY_NAMES[j]
        first = {"frame": i, "cycle": int(rec[i].fields["cycle"]), "field": name,
                 "recorded": int(a[i, j]), "replayed": int(b[i, j])}
        for j, name in enumerate(TELEMETRY_NAMES):
            col = np.abs(diff[:, j])
            k = int((col > 0).sum())
            if k:
                stats[name] = {"frames_differing": k, "max_abs": float(col.max()), "mean_abs": float(col.mean())}
    if len(rec) != len(rep):
        stats["_frame_count"] = {"recorded": len(rec), "replayed": len(rep)}
    return first, stats


def replay_main(argv: list[str]) -> int:
    ap = ArgumentParser(prog="quadhil replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("capture", help="a capture (.qcap) or a raw IMU dump")
    ap.add_argument("--json", action="store_true", help="print the whole result as JSON")
    ap.add_argument("--report", default=None, help="write the result as JSON here")
    ap.add_argument("--max-seconds", type=seconds(0.0), default=None, help="replay at most this much virtual time")
    from quadhil.run import add_firmware_argument

    add_firmware_argument(ap, "replay on", ". The capture must hold the RC receiver's pulses (device streams "
                          "rc1..rc5): the binary reads its references from them")
    a = ap.parse_args(argv)
    if a.max_seconds is not None and not a.max_seconds > 0:
        raise InputError(f"--max-seconds {a.max_seconds:g}: expected > 0")
    cap = read_capture(a.capture)
    if not cap.records:
        raise InputError("no data records (" + cap.damage.describe() + ")", where=a.capture)
    if cap.raw and not cap.header.get("frames"):
        raise InputError("neither a capture (no QCAP magic) nor"
                         f" a raw IMU dump (no MTData frame in "
                         f"{sum(len(r.data) for r in cap.records)} bytes)", where=a.capture)
    res = replay(cap, max_seconds=a.max_seconds, firmware=a.firmware)
    d = res.to_dict()
    if a.report:
        with open(a.report, "w", encoding="utf-8") as f:
            json.dump(d, f, indent=1, sort_keys=True)
            f.write("\n")
    if a.json:
        print(json.dumps(d, indent=1, sort_keys=True))
    else:
        print(f"{a.capture}: {res.recorded_frames} telemetry frames recorded, {res.replayed_frames} replayed")
        if res.identical:
            print("identical: the replayed PC-link output equals the recording, bit for bit and byte time for byte time")
        else:
            fd = res.first_divergence
            if fd:
                print(f"first divergence: frame {fd['frame']} (cycle {fd['cycle']}) field {fd['field']}: "
                      f"recorded {fd['recorded']}, replayed {fd['replayed']}")
            elif res.bytes_equal and res.times_equal:
                print("bytes and byte times equal as far as the capture goes, but the capture is damaged "
                      "(see the notes): not called identical")
            elif res.bytes_equal:
                print("bytes equal, byte times differ")
            if res.controller_identical:
                print("every telemetry field of every frame equal but the phase times the MCU measures of "
                      f"itself ({', '.join(SELF_TIMED)}): one controller, bit for bit")
            for name, s in sorted(res.field_stats.items()):
                if name.startswith("_"):
                    print(f"  frame count: recorded {s['recorded']}, replayed {s['replayed']}")
                else:
                    print(f"  {name:<16} {s['frames_differing']:6d} frames differ, max |d| {s['max_abs']:g}, "
                          f"mean |d| {s['mean_abs']:.4g}")
        for n in res.notes:
            print(f"note: {n}")
    return 0 if res.ok else 1
