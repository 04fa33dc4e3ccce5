"""The run's capture holds every UART byte at its exact MCLK time, one record per burst."""

from __future__ import annotations

from types import SimpleNamespace

from firmware import pins
from firmware.mcu.uart import UartLog
from hil.capture import read_capture
from quadhil.run import write_capture

MCLK = 32_000_000
BYTE = 2778  # one 8N1 byte at 115200 baud, in MCLK cycles (86.8 us)


def test_bytes_come_back_with_their_times_streams_and_directions(tmp_path):
    imu, pc = UartLog(pins.IMU_UART), UartLog(pins.PC_UART)
    # two MTData-like bursts 10 ms apart, 17 bytes each, ~0.47 ms between bytes (spread over 8 ms)
    for k in range(2):
        for i in range(17):
            imu.rx_t.append(k * 320_000 + i * 15_000)
            imu.rx_bytes.append((k * 17 + i) & 0xFF)
    # one telemetry burst from the board, back to back, and one command byte to it
    for i in range(5):
        pc.tx_t.append(400_000 + i * BYTE)
        pc.tx_bytes.append(0xA0 + i)
    pc.rx_t.append(123_456)
    pc.rx_bytes.append(0x55)
    emu = SimpleNamespace(mclk_hz=MCLK, uart_log={pins.IMU_UART: imu, pins.PC_UART: pc})
    write_capture(emu, tmp_path / "c.qcap")
    cap = read_capture(tmp_path / "c.qcap")
    assert cap.damage.ok and cap.header["clock"] == "mclk" and cap.header["mclk_hz"] == MCLK
    data, times = cap.stream_bytes("imu", "to_board")
    assert data == bytes(imu.rx_bytes) and times == list(imu.rx_t)
    assert len(cap.stream_records("imu")) == 2                  # one record per burst
    data, times = cap.stream_bytes("pc", "from_board")
    assert data == bytes(pc.tx_bytes) and times == list(pc.tx_t)
    assert cap.stream_bytes("pc", "to_board") == (b"\x55", [123_456])
    t_first = [r.t for r in cap.records]
    assert t_first == sorted(t_first)                            # records in time order


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def uart_traffic(draw):
    """Byte times (non-decreasing, gaps from back-to-back to seconds) and bytes."""
    n = draw(st.integers(0, 120))
    gaps = draw(st.lists(st.sampled_from([0, 1, BYTE, 15_000, 64_000, 64_001, 320_000, 32_000_000]),
                         min_size=n, max_size=n))
    t, times = draw(st.integers(0, 10**9)), []
    for g in gaps:
        t += g
        times.append(t)
    return times, draw(st.binary(min_size=n, max_size=n))


@settings(max_examples=60, deadline=None)
@given(uart_traffic(), uart_traffic(), uart_traffic())
def test_any_traffic_round_trips_through_the_capture(tmp_path_factory, imu_rx, pc_tx, pc_rx):
    imu, pc = UartLog(pins.IMU_UART), UartLog(pins.PC_UART)
    for log, attr, (times, data) in ((imu, "rx", imu_rx), (pc, "tx", pc_tx), (pc, "rx", pc_rx)):
        getattr(log, f"{attr}_t").extend(times)
        getattr(log, f"{attr}_bytes").extend(data)
    path = tmp_path_factory.mktemp("cap") / "c.qcap"
    write_capture(SimpleNamespace(mclk_hz=MCLK, uart_log={pins.IMU_UART: imu, pins.PC_UART: pc}), path)
    cap = read_capture(path)
    assert cap.damage.ok
    assert cap.stream_bytes("imu", "to_board") == (imu_rx[1], imu_rx[0])
    assert cap.stream_bytes("pc", "from_board") == (pc_tx[1], pc_tx[0])
    assert cap.stream_bytes("pc", "to_board") == (pc_rx[1], pc_rx[0])
