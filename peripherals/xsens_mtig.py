"""Xsens MTi-G attitude sensor on a UART, as the STR730 sees it (bus.UartDevice).

Thesis ch. 7.3: the IMU is the master of the control cycle; it sends an MTData frame (17 bytes,
Euler angles in 12.20, peripherals/xsens_protocol.py) every 10 ms at 115200 bit/s 8N1, and
"the delay between the beginning and the end of the frame is about 8 ms" because it computes
while it sends.

Byte schedule (our choice, docs/peripherals.md): frame k starts (start bit of the preamble) at
    S_k = phase + k * period                      (period 10 ms, phase configurable)
byte j = 0..16 starts at S_k + round(j * (span - T_byte) / 16) and completes T_byte later, with
T_byte = 10 bits / 115200 = 86.8 us and span = 8 ms, so the last byte completes at S_k + span
and the 17 bytes sit ~494.6 us apart. The firmware's cycle trigger is the preamble's
completion, S_k + T_byte (`trigger_time(k)`).

Attitude (our documented error model, MTi-G datasheet figures): the frame carries the plant's
true angles sampled at the preamble's completion, delayed by the `imu_delay` effect, plus
  - a constant bias per axis drawn once from N(0, sigma_b): sigma_b = 0.25 deg roll/pitch and
    0.5 deg yaw, so that 2 sigma equals the stated static accuracy (< 0.5 deg roll/pitch,
    < 1 deg heading);
  - white noise per frame N(0, 0.05 deg) on each axis (0.05 deg: the stated angular resolution);
  then the angles are put in the MTi-G's Euler ranges: roll and yaw in [-180, 180) (thesis
  ch. 5.2 "yaw limiter"), pitch in [-90, 90] (a tumbling vehicle's pitch past 90 deg is the
  same attitude as 180 - pitch with roll and yaw turned by 180 deg: `euler_ranges`).
All randomness comes from the Generator passed in: same seed, same bytes.

imu_delay (docs/effects.md): with delay_s = d * 10 ms the frame reports the truth sampled d
frames earlier; the device keeps the last d samples. Until d samples exist it repeats the
oldest it has. Samples are taken only for frames actually sent (none in config mode).

Configuration (MT0101P, the legacy MT protocol as the MTi-G speaks it; every request is
answered, with the error code the device gives where it refuses; docs/peripherals.md, "MTi-G",
lists each message):
  GoToConfig -> GoToConfigAck, stops MTData (a frame already scheduled, i.e. announced to the
  MCU by next_tx_time, is still sent in full, then the ack: a real MT may likewise send one
  more MTData after the request); GoToMeasurement -> ack, MTData resumes at the next slot of the
  same grid. Informational requests, in either state: ReqDID -> DeviceID, ReqProductCode ->
  ProductCode, ReqFWRev -> FirmwareRev, ReqHardwareVersion -> HardwareVersion; ReqData (in
  measurement) -> one MTData now. Configuration messages, in config state only (else Error
  0x04): ReqConfiguration -> Configuration (118 bytes), ReqDataLength -> DataLength,
  RestoreFactoryDef -> ack (the thesis's configuration again); SetOutputMode, SetOutputSettings,
  SetPeriod, SetOutputSkipFactor, SetErrorMode, SetLocationID, SetBaudrate: with data a set
  (ack; Error 0x21 parameter invalid for a mode/settings word the MTi-G does not produce or the
  model does not model, 0x03 for a period outside 225..1152 ticks, 0x20 for any rate but
  115200: the UART model's line rate is fixed), without data a request (the ack carries the
  value). Reset -> ResetAck, then, RESET_S later, WakeUp and the power-up window. Any other
  message -> Error 0x04 (message invalid). Every output mode of MT0101P is produced (raw, raw
  GPS, temperature, calibrated, orientation as quaternion / Euler / matrix, auxiliary,
  position, velocity, status, sample counter; float, 12.20 or 16.32) from the truth: see
  `_sample` for what each field reports. The thesis's configuration (orientation, Euler,
  12.20) takes the fast 17-byte path; any other gives messages of DataLength bytes spread over
  the 8 ms span when they fit in it (back to back otherwise).
  With wakeup=True the device starts as at power-up: it sends WakeUp at t = 0; a WakeUpAck
  within 500 ms keeps it in config mode, otherwise MTData starts at the first slot at or after
  500 ms (an ack cannot withdraw that first frame once it has been announced, see GoToConfig:
  one MTData frame at 500 ms then follows the WakeUp either way). A message with a bad checksum is ignored, as the device does. Replies go
  out REPLY_LATENCY_S after the request completes, back to back at line rate, never inside a
  frame (a reply that would not end before the next frame slot waits until that frame ends; one
  longer than the gap between frames, e.g. ProductCode in measurement, goes when the line is
  free and the slots it overlaps carry no MTData).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Final

import numpy as np
from mypy_extensions import mypyc_attr

from peripherals.bus import TruthSource
from peripherals.truth import TruthBase, VehicleTruth, native_truth
from peripherals.xsens_protocol import (
    BID_MASTER,
    ERROR_CODE,
    EXT_LEN,
    MID,
    MID_MTDATA,
    MODE_ORIENT,
    OUTPUT_MODE_ORIENTATION,
    OUTPUT_SETTINGS_EULER_1220,
    PREAMBLE,
    Configuration,
    MtSample,
    build_message,
    build_mtdata_codes,
    build_mtdata_payload,
    encode_1220,
    mtdata_length,
    output_config_error,
)
from quadbase.ports import ByteSource
from quadbase.timebase import CONTROL_PERIOD_S, DEFAULT_TIMEBASE, TimeBase

# --- datasheet values and our choices, as data (MTi-G leaflet / MT0101P; thesis ch. 7.3) ---
BAUD: Final = 115_200                 # bit/s, thesis ch. 7.3
BITS_PER_BYTE: Final = 10             # 8N1: start + 8 data + stop
PERIOD_S: Final = CONTROL_PERIOD_S    # 100 Hz MTData, thesis ch. 5.2 / 7.3
FRAME_SPAN_S: Final = 0.008           # preamble start to checksum end, thesis ch. 7.3 "about 8 ms"
REPLY_LATENCY_S: Final = 0.001        # our choice: time from a request's last byte to the reply
STATIC_ACCURACY_DEG = (0.5, 0.5, 1.0)      # MTi-G: roll/pitch < 0.5 deg, heading < 1 deg
BIAS_SIGMA_DEG = tuple(a / 2 for a in STATIC_ACCURACY_DEG)   # 2 sigma = stated accuracy
NOISE_SIGMA_DEG = (0.05, 0.05, 0.05)       # MTi-G angular resolution 0.05 deg
PERIOD_TICKS_100HZ: Final = 1152      # SetPeriod unit is 1/115200 s: 1152 ticks = 10 ms
DEVICE_ID: Final = 0x0140_0001        # our made-up serial number (DeviceID reply)
WAKEUP_WINDOW_S: Final = 0.5          # MT0101P: WakeUpAck must come within 500 ms of WakeUp
PRODUCT_CODE: Final = b"MTi-G-28A53G35".ljust(20)   # our choice: an MTi-G product code, space-padded to 20
FIRMWARE_REV: Final = bytes([2, 6, 0])   # our choice: major, minor, revision
HARDWARE_VERSION: Final = bytes([1, 3])  # our choice: major, minor
CONFIG_DATE: Final = b"20080301"         # our choice: when the configuration was stored (YYYYMMDD)
CONFIG_TIME: Final = b"12000000"         # HHMMSSss
PERIOD_TICKS_MIN: Final = 225            # MT0101P: 512 Hz is the fastest sampling
RESET_S: Final = 0.05                    # our choice: reset to WakeUp
ERROR_MODE_DEFAULT: Final = 1            # MT0101P: SetErrorMode default 0x0001
# What `_sample` reports beyond the attitude (our choices, docs/peripherals.md): the sensor at
# 25 degC; gravity 9.81 m/s^2; the Earth's field normalised to 1 with Lund's inclination; the
# earth frame's x north, y west, z up placed at Lund; the analog inputs grounded; the status
# byte self-test OK, XKF valid, GPS fix; raw codes 32768 + k * value
TEMP_C: Final = 25.0
G_MS2: Final = 9.81
MAG_INCLINATION_DEG: Final = 70.0
LAT0_DEG, LON0_DEG, ALT0_M = 55.7047, 13.1910, 50.0
EARTH_R_M: Final = 6_371_000.0
STATUS_OK: Final = 0x07                  # bit 0 self-test, bit 1 XKF valid, bit 2 GPS fix
RAW_PER_UNIT = (1000.0, 5000.0, 10000.0, 100.0)   # codes per m/s^2, per rad/s, per field unit, per degC
GPS_ACC = (2000, 5000, 50)               # hacc, vacc (mm), sacc (cm/s): MTi-G leaflet's 2.5 m CEP class
BAUD_CODE = {0x80: 921600, 0x00: 460800, 0x01: 230400, 0x02: 115200, 0x03: 76800, 0x04: 57600,
             0x05: 38400, 0x06: 28800, 0x07: 19200, 0x08: 14400, 0x09: 9600}   # MT0101P SetBaudrate


NOISE_BLOCK: Final = 256          # frames of noise drawn per numpy call (2.56 s at 100 Hz)


RAD_TO_DEG: Final = 180.0 / math.pi   # math.degrees(x) is x * (180 / pi), the same double (a test holds it)


def wrap_deg(a: float) -> float:
    """Wrap degrees to [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


def euler_ranges(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (deg) of one attitude in the ranges the MTi-G reports them in.

    The plant integrates the angles without bound; the device computes them from its
    orientation, so roll and yaw come in [-180, 180) and pitch in [-90, 90]. Angles already in
    range come back unchanged (the same doubles)."""
    if -90.0 <= pitch <= 90.0:
        return wrap_deg(roll), pitch, wrap_deg(yaw)
    p = wrap_deg(pitch)
    if p > 90.0:
        return wrap_deg(roll + 180.0), 180.0 - p, wrap_deg(yaw + 180.0)
    if p < -90.0:
        return wrap_deg(roll + 180.0), -180.0 - p, wrap_deg(yaw + 180.0)
    return wrap_deg(roll), p, wrap_deg(yaw)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class MTiG(ByteSource):
    """The MTi-G on a UART (bus.UartDevice; a ByteSource: its UART calls it natively): MTData
    every 10 ms plus config-message answers."""

    def __init__(
        self,
        truth: TruthSource,
        rng: np.random.Generator,
        *,
        timebase: TimeBase = DEFAULT_TIMEBASE,
        phase_s: float = 0.0,
        effects: object = None,
        imu_delay_s: float | None = None,
        bias_deg: tuple[float, float, float] | None = None,
        noise_deg: tuple[float, float, float] = NOISE_SIGMA_DEG,
        start_in_config: bool = False,
        wakeup: bool = False,
        keep_log: bool = False,
    ) -> None:
        self.truth = truth
        self._truth: TruthBase = native_truth(truth)     # called natively when it is the plant
        self.rng = rng
        self.tb = timebase
        self.t_byte: int = timebase.cycles(BITS_PER_BYTE / BAUD)
        self.period: int = timebase.cycles(PERIOD_S)
        self.span: int = timebase.cycles(FRAME_SPAN_S)
        self.phase: int = timebase.cycles(phase_s)
        if self.phase < 0:
            raise ValueError("phase_s must be >= 0")
        self.reply_latency: int = timebase.cycles(REPLY_LATENCY_S)
        # byte j of a frame completes at S_k + self.byte_offsets[j]
        self.byte_offsets: list[int] = [round(j * (self.span - self.t_byte) / 16) + self.t_byte for j in range(17)]
        delay = imu_delay_s if imu_delay_s is not None else float(getattr(effects, "imu_delay_s", 0.0) or 0.0)
        d = delay / PERIOD_S
        if delay < 0 or abs(d - round(d)) > 1e-9:
            raise ValueError(f"imu_delay_s must be a non-negative multiple of 0.01 s, got {delay!r}")
        self.delay_frames: int = int(round(d))
        self._history: deque[VehicleTruth] = deque(maxlen=self.delay_frames + 1)
        b = bias_deg if bias_deg is not None else rng.normal(0.0, BIAS_SIGMA_DEG)
        self.bias_deg: tuple[float, float, float] = (float(b[0]), float(b[1]), float(b[2]))
        self.noise_deg: tuple[float, float, float] = (float(noise_deg[0]), float(noise_deg[1]), float(noise_deg[2]))
        self._noise_block: list[float] = []   # NOISE_BLOCK frames x (roll, pitch, yaw), flat
        self._noise_i = 0                     # next frame's roll in _noise_block
        self.mode = "config" if start_in_config else "measurement"
        self.output_mode: int = OUTPUT_MODE_ORIENTATION
        self.output_settings: int = OUTPUT_SETTINGS_EULER_1220
        self.period_ticks: int = PERIOD_TICKS_100HZ
        self.skip_factor: int = 0
        self.error_mode: int = ERROR_MODE_DEFAULT
        self.location_id: int = 0
        self.baud_code: int = BAUD_CODE_115200   # the only rate SetBaudrate accepts
        self._thesis_format = True       # the 17-byte Euler 12.20 frame: the fast path
        self._frame_offs: list[int] = self.byte_offsets
        self._prev: VehicleTruth | None = None       # the previous sample (velocity, acceleration)
        self._prev_vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.log: list[tuple[int, int, int, float, float, float]] | None = [] if keep_log else None
        self._next_k = 0                 # next frame slot not yet scheduled
        self._mode_from = 0              # measurement resumes at slots starting at or after this
        # the transmission on the line (a frame or a reply; the next is scheduled when it is
        # all out): byte j completes at _tx_base + _tx_offs[j], _tx_pos bytes are out; a frame
        # (_tx_k = its slot, else -1) gets its bytes when its preamble goes (the truth sample)
        self._tx_base = 0
        self._tx_offs: list[int] = []
        self._tx_data = b""
        self._tx_n = 0
        self._tx_pos = 0
        self._tx_k = -1
        self._line_free = 0              # completion time of the last scheduled byte
        self._replies: deque[tuple[int, bytes]] = deque()   # (ready time, bytes)
        self._rx = bytearray()
        self._wakeup_until: int | None = None
        if wakeup and not start_in_config:
            # MT0101P power-up: the device sends WakeUp; a WakeUpAck within 500 ms keeps it in
            # config mode, otherwise it starts measuring (at the first slot after the window)
            self._replies.append((0, build_message(MID["WakeUp"])))
            self._wakeup_until = timebase.cycles(WAKEUP_WINDOW_S)
            self._mode_from = self._wakeup_until

    # --- timing the firmware needs --------------------------------------------------------
    def frame_start_time(self, k: int) -> int:
        """Start bit of frame slot k's preamble (MCLK cycles)."""
        return self.phase + k * self.period

    def trigger_time(self, k: int) -> int:
        """Completion of frame slot k's preamble: where the firmware's control cycle starts."""
        return self.frame_start_time(k) + self.t_byte

    def frame_start_times(self, n: int) -> list[int]:
        return [self.frame_start_time(k) for k in range(n)]

    # --- bus.UartDevice -------------------------------------------------------------------
    def next_tx_time(self) -> int | None:
        t = self.next_tx_at()
        return None if t < 0 else t

    def next_tx_at(self) -> int:
        pos = self._tx_pos
        if pos >= self._tx_n:
            self._schedule()
            pos = self._tx_pos
            if pos >= self._tx_n:
                return -1
        return self._tx_base + self._tx_offs[pos]

    def pop_tx(self, t: int) -> int:
        pos = self._tx_pos
        if pos >= self._tx_n:
            self._schedule()
            pos = self._tx_pos
        if pos >= self._tx_n or self._tx_base + self._tx_offs[pos] != t:
            raise ValueError(f"MTiG.pop_tx({t}): the next byte completes at {self.next_tx_time()}")
        if pos == 0 and self._tx_k >= 0:     # the preamble of frame k: sample now, fill the rest
            self._tx_data = self._make_frame(self._tx_k, t)
        self._tx_pos = pos + 1
        return self._tx_data[pos]

    def rx(self, t: int, byte: int) -> None:
        self._rx.append(byte & 0xFF)
        while True:
            msg = self._take_message()
            if msg is None:
                return
            self._handle(t, msg[0], msg[1])

    # --- inside ---------------------------------------------------------------------------
    def _make_frame(self, k: int, t: int) -> bytes:
        tr = self._truth.at(t)
        if self.delay_frames:
            hist = self._history
            hist.append(tr)
            old = hist[0]                # maxlen = delay + 1: [0] is delay frames ago
        else:
            old = tr
        i = self._noise_i
        block = self._noise_block
        if i >= len(block):
            block = self._noise_block = self._noise_draw()
            i = 0
        self._noise_i = i + 3
        bias = self.bias_deg
        roll, pitch, yaw = euler_ranges(old.roll_rad * RAD_TO_DEG + bias[0] + block[i],
                                        old.pitch_rad * RAD_TO_DEG + bias[1] + block[i + 1],
                                        old.yaw_rad * RAD_TO_DEG + bias[2] + block[i + 2])
        if not self._thesis_format:
            if self.log is not None:
                self.log.append((k, t, tr.t, roll, pitch, yaw))
            return build_message(MID_MTDATA, build_mtdata_payload(
                self.output_mode, self.output_settings, self._sample(old, roll, pitch, yaw, k)))
        cr, cp, cy = encode_1220(roll), encode_1220(pitch), encode_1220(yaw)
        if self.log is not None:
            self.log.append((k, t, tr.t, cr / 2**20, cp / 2**20, cy / 2**20))
        return build_mtdata_codes(cr, cp, cy)

    def _sample(self, tr: VehicleTruth, roll: float, pitch: float, yaw: float, k: int) -> MtSample:
        """Every MTData field from the truth sampled for this frame (the constants above say
        what is a choice). Velocity is the change of position since the previous frame and the
        acceleration the change of that velocity (0 at the first frame); the calibrated
        vectors are in the sensor frame (the body frame: x forward, y left, z up), the
        accelerometer reading the specific force a - g."""
        prev = self._prev
        vel = (0.0, 0.0, 0.0)
        acc_e = (0.0, 0.0, 0.0)
        if prev is not None and tr.t > prev.t:
            dt = (tr.t - prev.t) / self.tb.mclk_hz
            vel = ((tr.x_m - prev.x_m) / dt, (tr.y_m - prev.y_m) / dt, (tr.z_m - prev.z_m) / dt)
            pv = self._prev_vel
            acc_e = ((vel[0] - pv[0]) / dt, (vel[1] - pv[1]) / dt, (vel[2] - pv[2]) / dt)
        self._prev = tr
        self._prev_vel = vel
        cr, sr = math.cos(tr.roll_rad), math.sin(tr.roll_rad)
        cp, sp = math.cos(tr.pitch_rad), math.sin(tr.pitch_rad)
        cy, sy = math.cos(tr.yaw_rad), math.sin(tr.yaw_rad)
        # R = Rz Ry Rx (body -> earth, thesis eq. A.3); a vector v in the earth frame reads R^T v
        rt = ((cy * cp, sy * cp, -sp),
              (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr),
              (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr))
        f_e = (acc_e[0], acc_e[1], acc_e[2] + G_MS2)
        inc = math.radians(MAG_INCLINATION_DEG)
        m_e = (math.cos(inc), 0.0, -math.sin(inc))
        acc = _rot(rt, f_e)
        mag = _rot(rt, m_e)
        gyr = (tr.p_rad_s, tr.q_rad_s, tr.r_rad_s)
        lat = LAT0_DEG + math.degrees(tr.x_m / EARTH_R_M)
        lon = LON0_DEG - math.degrees(tr.y_m / (EARTH_R_M * math.cos(math.radians(LAT0_DEG))))
        alt = ALT0_M + tr.z_m
        ka, kg, km, kt = RAW_PER_UNIT
        raw = tuple([32768 + round(v * ka) for v in acc] + [32768 + round(v * kg) for v in gyr]
                    + [32768 + round(v * km) for v in mag] + [32768 + round(TEMP_C * kt)])
        press = 101325.0 * (1.0 - 2.25577e-5 * alt) ** 5.25588          # ISA, Pa
        itow = (tr.t * 1000 // self.tb.mclk_hz) % 604_800_000
        rawgps = (int(press / 2) & 0xFFFF, 0, itow, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                  round(vel[0] * 100), round(-vel[1] * 100), round(-vel[2] * 100),
                  GPS_ACC[0], GPS_ACC[1], GPS_ACC[2], 0)
        return MtSample(temp_c=TEMP_C, acc=acc, gyr=gyr, mag=mag, euler_deg=(roll, pitch, yaw),
                        ain=(0, 0), lla=(lat, lon, alt), vel=vel, status=STATUS_OK,
                        counter=k * (self.skip_factor + 1), raw=raw, rawgps=rawgps)

    def _noise_draw(self) -> list[float]:
        """NOISE_BLOCK frames of N(0, sigma) noise (deg), (roll, pitch, yaw) per frame, flat.
        One numpy call instead of one per frame: the Generator fills a (n, 3) block with the
        very numbers n calls of size 3 would give, so the stream is unchanged, as long as the
        MTi-G owns its generator (the Emulation spawns one per device); .tolist() hands out
        Python floats of the same values."""
        block: list[float] = (self.rng.normal(0.0, 1.0, (NOISE_BLOCK, 3))
                              * np.asarray(self.noise_deg)).ravel().tolist()
        return block

    def _noise(self) -> list[float]:
        """The next frame's three N(0, sigma) noise samples, deg (the stream _make_frame uses)."""
        i = self._noise_i
        if i >= len(self._noise_block):
            self._noise_block = self._noise_draw()
            i = 0
        self._noise_i = i + 3
        return self._noise_block[i:i + 3]

    def _schedule(self) -> None:
        """Put the next transmission (a frame or a reply) on the line (the line is idle: every
        byte of the previous one is out)."""
        slot = -1
        if self.mode == "measurement" and self.period > 0:
            earliest = max(self._line_free, self._mode_from)     # first slot starting at/after it
            slot = max(self._next_k, -((self.phase - earliest) // self.period))
        if self._replies:
            ready, data = self._replies[0]
            start = max(ready, self._line_free)
            end = start + len(data) * self.t_byte
            # a reply too long for the gap between two frames goes when the line is free, and
            # the frame slots it overlaps are skipped (else it would wait for ever)
            if slot < 0 or end <= self.frame_start_time(slot) or \
                    len(data) * self.t_byte > self.period - self._frame_offs[-1]:
                self._replies.popleft()
                tb = self.t_byte
                self._tx_base = start
                self._tx_offs = [(i + 1) * tb for i in range(len(data))]
                self._tx_data = data
                self._tx_n = len(data)
                self._tx_pos = 0
                self._tx_k = -1
                self._line_free = end
                return
        if slot >= 0:
            s = self.frame_start_time(slot)
            offs = self._frame_offs
            self._tx_base = s
            self._tx_offs = offs
            self._tx_data = b""
            self._tx_n = len(offs)
            self._tx_pos = 0
            self._tx_k = slot
            self._line_free = s + offs[-1]
            self._next_k = slot + 1

    def _take_message(self) -> tuple[int, bytes] | None:
        """Next complete message from the RX buffer: (mid, data); drops junk/bad checksums."""
        buf = self._rx
        while True:
            i = buf.find(PREAMBLE)
            if i < 0:
                buf.clear()
                return None
            del buf[:i]
            if len(buf) < 4:
                return None
            if buf[1] != BID_MASTER:
                del buf[:1]
                continue
            hdr, n = 4, buf[3]
            if n == EXT_LEN:
                if len(buf) < 6:
                    return None
                hdr, n = 6, (buf[4] << 8) | buf[5]
            total = hdr + n + 1
            if len(buf) < total:
                return None
            if sum(buf[1:total]) & 0xFF:
                del buf[:1]              # bad checksum: ignored, rescan from the next byte
                continue
            mid, data = buf[2], bytes(buf[hdr:hdr + n])
            del buf[:total]
            return mid, data

    def _reply(self, t: int, mid: int, data: bytes = b"") -> None:
        self._replies.append((t + self.reply_latency, build_message(mid, data)))

    def _error(self, t: int, code: str) -> None:
        self._reply(t, MID["Error"], bytes([ERROR_CODE[code]]))

    def _handle(self, t: int, mid: int, data: bytes) -> None:
        config = self.mode == "config"
        if mid == MID["WakeUpAck"]:
            if self._wakeup_until is not None and t < self._wakeup_until:
                self.mode = "config"             # no reply: the ack is the host's answer
            self._wakeup_until = None
            return
        if mid == MID["GoToConfig"]:
            # a frame already scheduled (announced by next_tx_time) is still sent: an announced
            # byte is a commitment to the MCU's UART model (bus.UartDevice)
            self.mode = "config"
            self._reply(t, mid + 1)
        elif mid == MID["GoToMeasurement"]:
            if config:
                self.mode = "measurement"
                self._mode_from = t + self.reply_latency
            self._reply(t, mid + 1)
        elif mid == MID["ReqDID"]:
            self._reply(t, MID["DeviceID"], DEVICE_ID.to_bytes(4, "big"))
        elif mid == MID["ReqProductCode"]:
            self._reply(t, MID["ProductCode"], PRODUCT_CODE)
        elif mid == MID["ReqFWRev"]:
            self._reply(t, MID["FirmwareRev"], FIRMWARE_REV)
        elif mid == MID["ReqHardwareVersion"]:
            self._reply(t, MID["HardwareVersion"], HARDWARE_VERSION)
        elif mid == MID["Reset"]:
            self._reply(t, mid + 1)
            self._reset(t)
        elif mid == MID["ReqData"]:
            if config:
                self._error(t, "message_invalid")
            else:
                self._reply_frame(t)
        elif not config:
            self._error(t, "message_invalid")   # every other message needs config mode
        elif mid == MID["ReqConfiguration"]:
            self._reply(t, MID["Configuration"], self.configuration())
        elif mid == MID["ReqDataLength"]:
            self._reply(t, MID["DataLength"], self.data_length().to_bytes(2, "big"))
        elif mid == MID["RestoreFactoryDef"]:
            self._restore_defaults()
            self._reply(t, mid + 1)
        elif mid in _SETTINGS:
            self._setting(t, mid, data)
        else:
            self._error(t, "message_invalid")

    def _setting(self, t: int, mid: int, data: bytes) -> None:
        """A Set* message: without data a request (the ack carries the value), with data a set."""
        width, attr = _SETTINGS[mid]
        if not data:
            self._reply(t, mid + 1, int(getattr(self, attr)).to_bytes(width, "big"))
            return
        if len(data) != width:
            self._error(t, "message_invalid")
            return
        value = int.from_bytes(data, "big")
        why = self._setting_refusal(mid, value)
        if why is not None:
            self._error(t, why)
            return
        setattr(self, attr, value)
        self._configured()
        self._reply(t, mid + 1)

    def _setting_refusal(self, mid: int, value: int) -> str | None:
        if mid == MID["SetOutputMode"]:
            return None if output_config_error(value, OUTPUT_SETTINGS_EULER_1220) is None else "parameter_invalid"
        if mid == MID["SetOutputSettings"]:
            return None if output_config_error(MODE_ORIENT, value) is None else "parameter_invalid"
        if mid == MID["SetPeriod"]:
            return None if PERIOD_TICKS_MIN <= value <= PERIOD_TICKS_100HZ else "period_invalid"
        if mid == MID["SetErrorMode"]:
            return None if 0 <= value <= 3 else "parameter_invalid"
        if mid == MID["SetBaudrate"]:
            # only the thesis's 115200 is modelled (the UART model's line rate is fixed)
            return None if BAUD_CODE.get(value) == BAUD else "baudrate_invalid"
        return None

    def data_length(self) -> int:
        """MTData's data length in the present configuration (DataLength's answer)."""
        return mtdata_length(self.output_mode, self.output_settings)

    def configuration(self) -> bytes:
        """The Configuration message's 118 bytes (MT0101P layout, xsens_protocol.Configuration)."""
        return bytes(Configuration.build(dict(
            master_did=DEVICE_ID, sampling_period=self.period_ticks, output_skip_factor=self.skip_factor,
            syncin_mode=0, syncin_skip_factor=0, syncin_offset=0, date=CONFIG_DATE, time=CONFIG_TIME,
            reserved_host=bytes(32), reserved_client=bytes(32), num_devices=1, device_id=DEVICE_ID,
            data_length=self.data_length(), output_mode=self.output_mode,
            output_settings=self.output_settings, reserved_device=bytes(8))))

    def _configured(self) -> None:
        """Derive the frame schedule from the configuration: the output period, the fast path,
        the byte offsets of a frame of this length."""
        self._thesis_format = (self.output_mode == OUTPUT_MODE_ORIENTATION
                               and self.output_settings == OUTPUT_SETTINGS_EULER_1220)
        period = 0
        if self.skip_factor != 0xFFFF:           # 0xFFFF: MTData only on ReqData
            period = self.tb.cycles(self.period_ticks * (self.skip_factor + 1) / BAUD)
        if period != self.period and period > 0 and self.period > 0:
            # the slots still to come keep their numbers: frame_start_time(_next_k) stays
            self.phase += self._next_k * (self.period - period)
        self.period = period
        if self._thesis_format:
            self._frame_offs = self.byte_offsets
            return
        n = 4 + self.data_length() + 1 + (2 if self.data_length() >= EXT_LEN else 0)
        tb = self.t_byte
        span = max(n * tb, min(self.span, (period if period > 0 else self.span) - tb))
        self._frame_offs = [round(j * (span - tb) / (n - 1)) + tb for j in range(n)]

    def _restore_defaults(self) -> None:
        self.output_mode = OUTPUT_MODE_ORIENTATION
        self.output_settings = OUTPUT_SETTINGS_EULER_1220
        self.period_ticks = PERIOD_TICKS_100HZ
        self.skip_factor = 0
        self.error_mode = ERROR_MODE_DEFAULT
        self.location_id = 0
        self._configured()

    def _reset(self, t: int) -> None:
        """MT0101P Reset: the device restarts with its stored configuration, sends WakeUp and
        waits 500 ms for a WakeUpAck (config mode) before it measures."""
        t_wake = t + self.reply_latency + self.tb.cycles(RESET_S)
        self._replies.append((t_wake, build_message(MID["WakeUp"])))
        self.mode = "measurement"
        self._wakeup_until = t_wake + self.tb.cycles(WAKEUP_WINDOW_S)
        self._mode_from = self._wakeup_until

    def _reply_frame(self, t: int) -> None:
        """ReqData: one MTData message of the present configuration, sampled now."""
        tr = self._truth.at(t)
        noise = self._noise()
        bias = self.bias_deg
        roll = wrap_deg(tr.roll_rad * RAD_TO_DEG + bias[0] + noise[0])
        pitch = tr.pitch_rad * RAD_TO_DEG + bias[1] + noise[1]
        yaw = wrap_deg(tr.yaw_rad * RAD_TO_DEG + bias[2] + noise[2])
        data = build_mtdata_payload(self.output_mode, self.output_settings,
                                    self._sample(tr, roll, pitch, yaw, self._next_k))
        self._reply(t, MID_MTDATA, data)


def _rot(m: tuple[tuple[float, float, float], ...], v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2])


BAUD_CODE_115200: Final = 0x02
# the Set* messages (MT0101P): data width, and the attribute that holds the value
_SETTINGS: Final = {MID["SetOutputMode"]: (2, "output_mode"), MID["SetOutputSettings"]: (4, "output_settings"),
                    MID["SetPeriod"]: (2, "period_ticks"), MID["SetOutputSkipFactor"]: (2, "skip_factor"),
                    MID["SetErrorMode"]: (2, "error_mode"), MID["SetLocationID"]: (2, "location_id"),
                    MID["SetBaudrate"]: (1, "baud_code")}
