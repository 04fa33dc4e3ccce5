"""The capture format: round trip, crash safety, damage reports, raw dumps."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
from hypothesis import given, settings, strategies as st

from hil.capture import (
    CLOCK_HOST_NS,
    CLOCK_MCLK,
    MAGIC,
    CaptureWriter,
    mtdata_frame_starts,
    parse_capture,
    read_capture,
)

REPO = Path(__file__).resolve().parents[2]


def mtdata(roll_deg: float, pitch_deg: float, yaw_deg: float) -> bytes:
    body = bytes([0xFF, 0x32, 0x0C]) + struct.pack(">iii", *(round(a * 2**20) for a in (roll_deg, pitch_deg, yaw_deg)))
    return b"\xfa" + body + bytes([(-sum(body)) & 0xFF])


chunks = st.lists(
    st.tuples(
        st.integers(0, 2**40),
        st.sampled_from(["imu", "pc", "rc"]),
        st.sampled_from(["to_board", "from_board"]),
        st.binary(min_size=1, max_size=40),
        st.booleans(),
    ),
    max_size=25,
)


@settings(max_examples=60, deadline=None)
@given(chunks)
def test_every_record_reads_back_exactly(tmp_path_factory, items):
    path = tmp_path_factory.mktemp("cap") / "c.qcap"
    with CaptureWriter(path, CLOCK_MCLK, mclk_hz=32_000_000) as w:
        w.declare_stream("imu", baud=115200)
        for t, s, d, data, per_byte in items:
            w.write(t, s, d, data, times=[t + 3 * i for i in range(len(data))] if per_byte else None)
    cap = read_capture(path)
    assert cap.damage.ok
    assert cap.header["clock"] == "mclk" and cap.header["mclk_hz"] == 32_000_000
    assert cap.streams["imu"]["baud"] == 115200
    got = [(r.t, r.stream, r.direction, r.data, r.times is not None) for r in cap.records]
    assert got == [(t, s, d, data, pb) for t, s, d, data, pb in items]
    for r, (t, _, _, data, pb) in zip(cap.records, items):
        assert r.byte_times() == ([t + 3 * i for i in range(len(data))] if pb else [t] * len(data))


def _sample_capture(tmp_path: Path, n: int = 30) -> tuple[Path, list[bytes]]:
    path = tmp_path / "s.qcap"
    sent = []
    with CaptureWriter(path, CLOCK_HOST_NS) as w:
        w.declare_stream("imu", baud=115200)
        for k in range(n):
            fr = mtdata(k * 0.5, -k * 0.25, 170 + k)
            sent.append(fr)
            w.write(1_000_000 + k * 10_000_000, "imu", "to_board", fr)
    return path, sent


def test_truncated_anywhere_reads_up_to_last_complete_record(tmp_path):
    path, sent = _sample_capture(tmp_path, n=6)
    blob = path.read_bytes()
    full = read_capture(path)
    ends = [r.offset for r in full.records] + [len(blob)]
    for cut in range(len(MAGIC), len(blob) + 1):
        cap = parse_capture(blob[:cut])
        complete = sum(1 for e in ends[1:] if e <= cut)
        assert [r.data for r in cap.records] == sent[:complete], cut
        # the cut is either clean (on a record boundary) or reported as a truncated tail
        clean = cut in _record_boundaries(blob)
        assert (cap.damage.truncated_tail is None) == clean, cut
        assert not cap.damage.skipped, cut


def _record_boundaries(blob: bytes) -> set[int]:
    pos, out = len(MAGIC), {len(MAGIC)}
    while pos < len(blob):
        (length,) = struct.unpack_from("<I", blob, pos + 4)
        pos += 8 + length + 4
        out.add(pos)
    return out


def test_corruption_in_the_middle_skips_only_the_damaged_record(tmp_path):
    path, sent = _sample_capture(tmp_path, n=10)
    blob = bytearray(path.read_bytes())
    recs = read_capture(path).records
    victim = recs[4]
    blob[victim.offset + 14] ^= 0x40          # a bit flip inside record 4's payload
    cap = parse_capture(bytes(blob))
    assert [r.data for r in cap.records] == sent[:4] + sent[5:]
    assert len(cap.damage.skipped) == 1
    off, length, reason = cap.damage.skipped[0]
    assert off == victim.offset and length == recs[5].offset - victim.offset
    assert "CRC" in reason


def test_kill_9_mid_capture_leaves_a_readable_file(tmp_path):
    path = tmp_path / "k.qcap"
    code = textwrap.dedent(
        f"""
        import sys, time
        sys.path.insert(0, {str(REPO)!r})
        from hil.capture import CaptureWriter, CLOCK_HOST_NS
        w = CaptureWriter({str(path)!r}, CLOCK_HOST_NS)
        k = 0
        while True:
            w.write(time.monotonic_ns(), "imu", "to_board", k.to_bytes(4, "little") * 50)
            k += 1
            if k == 200:
                print("ready", flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"ready"
    time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    cap = read_capture(path)
    assert len(cap.records) >= 200
    # every record that reads back is complete and in order; at most the last one was torn
    for k, r in enumerate(cap.records):
        assert r.data == k.to_bytes(4, "little") * 50
    assert not cap.damage.skipped
    ts = [r.t for r in cap.records]
    assert ts == sorted(ts)


def test_raw_dump_timing_rebuilt_from_the_100hz_cadence(tmp_path):
    frames = [mtdata(1.0, 2.0, float(k)) for k in range(20)]
    junk = b"\xfa\x00\x11"                    # a false preamble and junk between frames 3 and 4
    raw = b"".join(frames[:4]) + junk + b"".join(frames[4:])
    path = tmp_path / "dump.bin"
    path.write_bytes(raw[5:])                 # the dump starts mid-frame, as `cat` would
    cap = read_capture(path)
    assert cap.raw and cap.header["clock"] == "rebuilt_100hz_ns"
    frame_recs = [r for r in cap.records if len(r.data) == 17 and r.data[0] == 0xFA]
    assert [r.data for r in frame_recs] == frames[1:]
    assert [r.t for r in frame_recs] == [k * 10_000_000 for k in range(19)]
    assert b"".join(r.data for r in cap.records) == raw[5:]


def test_false_preamble_inside_a_frame_does_not_cost_the_frame():
    fr = mtdata(0.0, 0.0, 0.0)
    tricky = mtdata(-1.0, 0.0, 0.0)           # contains bytes that could look like a preamble
    blob = b"\xfa\xff\x32\x0c\x00" + fr + tricky
    assert mtdata_frame_starts(blob) == [5, 22]


def test_missing_file_is_an_input_error(tmp_path):
    import pytest

    from quadbase.errors import InputError

    with pytest.raises(InputError, match="nope.qcap"):
        read_capture(tmp_path / "nope.qcap")


class _Log:
    """A UartLog's shape (firmware/mcu/uart.py): byte times and bytes each way."""

    def __init__(self, rx_t, rx_bytes, tx_t, tx_bytes):
        self.rx_t, self.rx_bytes, self.tx_t, self.tx_bytes = rx_t, rx_bytes, tx_t, tx_bytes


def _one_by_one(path, uart_log, mclk_hz, streams, devices):
    """write_uart_logs's file written as its docstring says, one write() per burst and per
    device item: the reference for the writer that encodes them all at once."""
    from hil.capture import CHUNK_GAP_S, FROM_BOARD, TO_BOARD

    gap = int(CHUNK_GAP_S * mclk_hz)
    chunks = []
    for order, (uart, log) in enumerate(sorted(uart_log.items())):
        for d, ts, data in ((TO_BOARD, log.rx_t, log.rx_bytes), (FROM_BOARD, log.tx_t, log.tx_bytes)):
            a = 0
            for i in range(1, len(ts) + 1):
                if i == len(ts) or ts[i] - ts[i - 1] > gap:
                    chunks.append((ts[a], order * 2 + d, streams[uart], d, bytes(data[a:i]), list(ts[a:i])))
                    a = i
    chunks.sort(key=lambda c: (c[0], c[1]))
    with CaptureWriter(path, CLOCK_MCLK, mclk_hz=mclk_hz) as w:
        for uart in sorted(uart_log):
            w.declare_stream(streams[uart], uart=uart)
        for t0, _, stream, d, data, times in chunks:
            w.write(t0, stream, d, data, times=times)
        for name, s in devices.streams.items():
            w.declare_stream(name, kind=s.kind, device=True)
        for name, s in devices.streams.items():
            for t, v in s.items:
                w.write(t, name, TO_BOARD, s.encode(v))


byte_times = st.lists(st.integers(0, 200_000), max_size=60).map(lambda d: list(np.cumsum(d)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(byte_times, byte_times), min_size=1, max_size=3),
       st.lists(st.tuples(st.integers(0, 2**40), st.floats(allow_nan=False)), max_size=20),
       st.lists(st.tuples(st.integers(0, 2**40), st.integers(0, 1)), max_size=5),
       st.lists(st.tuples(st.integers(0, 2**40), st.tuples(st.integers(0, 4), st.integers(0, 255),
                                                           st.integers(0, 255))), max_size=20))
def test_the_emulators_capture_is_its_records_written_one_by_one(tmp_path_factory, logs, analog, pin, i2c):
    """write_uart_logs encodes every record of a run at once: the same bytes as writing each
    burst (bytes closer than 2 ms) and each device item by itself, in time order across streams."""
    from hil.capture import write_uart_logs
    from hil.device_log import ANALOG, I2C, PIN, DeviceStream

    uart_log = {f"UART{k}": _Log(rx, bytes(i % 251 for i in range(len(rx))), tx, bytes(range(len(tx))))
                for k, (rx, tx) in enumerate(logs)}
    streams = {u: f"s{u[-1]}" for u in uart_log}
    devices = types.SimpleNamespace(streams={"sonar": DeviceStream("sonar", I2C, sorted(i2c)),
                                             "ir": DeviceStream("ir", ANALOG, sorted(analog)),
                                             "oc1": DeviceStream("oc1", PIN, sorted(pin))})
    d = tmp_path_factory.mktemp("cap")
    write_uart_logs(d / "bulk.qcap", uart_log, 32_000_000, streams, devices=devices)
    _one_by_one(d / "ref.qcap", uart_log, 32_000_000, streams, devices)
    assert (d / "bulk.qcap").read_bytes() == (d / "ref.qcap").read_bytes()
