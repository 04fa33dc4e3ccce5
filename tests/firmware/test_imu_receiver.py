"""The firmware's MTData parser on damaged streams (hypothesis): junk between frames, stray
preambles, never costs a valid frame its cycle."""

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware.flight_board import flight_board
from firmware.controller import ST_NEW
from tests.firmware._devices import ScriptedUart, mtdata_schedule

MCLK = 32_000_000
MS = MCLK // 1000
T_BYTE = round(10 * MCLK / 115200)

angle = st.integers(-(180 << 20), (180 << 20) - 1)


@settings(max_examples=25, deadline=None)
@given(angles=st.lists(st.tuples(angle, angle, angle), min_size=3, max_size=5),
       junk=st.lists(st.lists(st.one_of(st.sampled_from([0xFA, 0xFF, 0x32, 0x0C, 0x04, 0x00]),
                                        st.integers(0, 255)), max_size=6), min_size=5, max_size=5))
def test_every_valid_frame_gets_its_cycle_with_its_angles(angles, junk):
    starts = [MS + k * 10 * MS for k in range(len(angles))]
    items = []
    for k, (s, a) in enumerate(zip(starts, angles)):
        items += mtdata_schedule([s], T_BYTE, 8 * MS, angles=a)
        # junk bytes in the quiet 2 ms after the frame, back to back at the line rate
        t0 = s + 8 * MS + 2 * T_BYTE
        items += [(t0 + i * T_BYTE, b) for i, b in enumerate(junk[k])]
    items.sort()
    b = flight_board()
    b.attach_imu(ScriptedUart(items))
    recs = []
    b.firmware.attach_probe(recs.append)
    b.run_until(starts[-1] + 30 * MS)
    got = [(r.roll_q20, r.pitch_q20, r.yaw_q20) for r in recs if r.imu_status == ST_NEW]
    assert got == [tuple(a) for a in angles]
    assert b.counters()["imu_frames"] == len(angles)


def test_the_bulk_data_path_is_bit_identical_to_byte_by_byte():
    import numpy as np

    from peripherals.xsens_mtig import MTiG
    from tests.firmware._devices import ConstTruth

    def run(bulk):
        b = flight_board()
        b.attach_imu(MTiG(ConstTruth(roll=0.1, yaw=2.0), np.random.default_rng(3), phase_s=0.001))
        b.run_until(0)                               # power-on attaches the parser
        if not bulk:                                 # the parser's rx alone, byte by byte
            u = b.uart["UART0"]
            u.rx_handler = u.rx_parser.rx
            u.rx_parser = None
        recs = []
        b.firmware.attach_probe(recs.append)
        b.run_until(MCLK // 5)
        return (b.trace.records, [(r.roll_q20, r.pitch_q20, r.yaw_q20, r.t_ctrl_end) for r in recs],
                b.eic.isr_cycles_total, b.eic.requests, list(b.uart_log["UART0"].rx_t))

    fast, slow = run(True), run(False)
    assert fast == slow and len(fast[1]) >= 15
