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
