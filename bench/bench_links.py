"""Benchmark the links and the pacer (run by hand: python bench/bench_links.py).

Reports, measured in this one run:
- pty throughput read in chunks (read(in_waiting)) against byte by byte, and their ratio;
- capture writer throughput (durable = one os.write per record, and buffered) and the reader's;
- pacer lateness at 100 Hz deadlines for 2 s (p50, p99, max);
- the host's wakeup baseline: a process that only sleeps to 2 kHz deadlines (SCHED_FIFO when
  allowed) for 2 s, the floor under the HIL loops' lateness (CPU steal shows here).
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hil.capture import CLOCK_HOST_NS, CLOCK_MCLK, CaptureWriter, read_capture  # noqa: E402
from hil.links import open_link  # noqa: E402
from hil.pacing import Pacer, wakeup_baseline  # noqa: E402


def pty_rate(chunked: bool, nbytes: int) -> float:
    link = open_link("pty")
    peer = open_link(link.path + ":115200")
    payload = bytes(range(256)) * (nbytes // 256)

    def writer():
        for i in range(0, len(payload), 4096):
            link.write(payload[i:i + 4096])

    th = threading.Thread(target=writer)
    t0 = time.perf_counter()
    th.start()
    got = 0
    while got < len(payload):
        if chunked:
            got += len(peer.read(0.05))
        else:
            got += len(peer.port.read(1))
    dt = time.perf_counter() - t0
    th.join()
    link.close()
    peer.close()
    return len(payload) / dt


def main() -> None:
    chunk = pty_rate(True, 4 << 20)
    byte = pty_rate(False, 64 << 10)
    print(f"pty read in chunks:   {chunk / 1e6:8.2f} MB/s")
    print(f"pty read byte a time: {byte / 1e6:8.3f} MB/s   (chunked / bytewise = {chunk / byte:.0f}x)")

    with tempfile.TemporaryDirectory() as d:
        rec = bytes(17)
        for durable in (True, False):
            p = Path(d) / f"w{durable}.qcap"
            n = 20000
            t0 = time.perf_counter()
            with CaptureWriter(p, CLOCK_HOST_NS if durable else CLOCK_MCLK, durable=durable) as w:
                for k in range(n):
                    w.write(k, "imu", "to_board", rec)
            dt = time.perf_counter() - t0
            print(f"capture write ({'durable' if durable else 'buffered'}): {n / dt:10.0f} records/s")
        t0 = time.perf_counter()
        cap = read_capture(p)
        dt = time.perf_counter() - t0
        print(f"capture read:                {len(cap.records) / dt:10.0f} records/s "
              f"({os.path.getsize(p) / dt / 1e6:.1f} MB/s)")

    p = Pacer(speed=1.0)
    p.start(0.0)
    for k in range(1, 201):
        p.wait_until(k * 0.01)
    s = p.stats()
    print(f"pacer 100 Hz x 200: lateness p50 {s['lateness_p50_ms']:.3f} ms, p99 {s['lateness_p99_ms']:.3f} ms, "
          f"max {s['lateness_max_ms']:.3f} ms, slips {s['slips']}")
    b = wakeup_baseline(2.0)
    print(f"host wakeup baseline ({b['priority']}, {b['period_ms']} ms deadlines): p50 {b['lateness_p50_ms']:.3f} ms, "
          f"p99 {b['lateness_p99_ms']:.3f} ms, max {b['lateness_max_ms']:.3f} ms")


if __name__ == "__main__":
    main()
