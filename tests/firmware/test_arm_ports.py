"""The ARM ports' interrupt lines (firmware/arm_ports.py): a request comes when its line rises."""

from firmware.arm_ports import EicPort, TimeBasePort
from firmware.mcu.eic import IRQ_CHANNELS, Eic
from firmware.mcu.tb import Tb
from firmware.scheduler import Scheduler


def _tb0():
    """TB0 behind its ARM port, counting 100 cycles a period from CR.SC, and the EIC's port."""
    s = Scheduler()
    port = EicPort(Eic())
    tb = Tb("TB0", s, None, IRQ_CHANNELS["TB0"])
    TimeBasePort(tb, port)
    tb.regs.write("PR", 0)
    tb.regs.write("VR", 99)
    return s, port, tb.regs, IRQ_CHANNELS["TB0"]


def test_tb0_interrupt_enabled_after_its_flag_is_up_requests_at_once():
    """ECM set while SR.EC is already up: the EIC's input is the level EC & ECM, so the request is
    pending the instant MR is written, not at the next end of count (the firmware may enable
    the interrupt late, after the flag rose)."""
    s, port, r, ch = _tb0()
    r.write("CR", r.read("CR") | 0x0002)                    # TB_Cmd(ENABLE), interrupt off
    s.run_until(150)
    assert r.read("SR") & 1                                 # EC up, nothing requested
    assert not port.pending >> ch & 1
    r.write("MR", r.read("MR") | 0x0001)                    # TB_ITConfig(ENABLE)
    assert port.pending >> ch & 1
    assert r.read("MR") & 1


def test_tb0_interrupt_enabled_with_no_flag_waits_for_the_end_of_count():
    s, port, r, ch = _tb0()
    r.write("MR", 0x0001)
    r.write("CR", r.read("CR") | 0x0002)
    s.run_until(50)
    assert not port.pending >> ch & 1
    s.run_until(150)
    assert port.pending >> ch & 1
