"""Registers declared as data: names, offsets, reset values, access, and loud unmodelled ones."""

import pytest

from firmware.mcu import adc, eic, i2c, tim, uart
from firmware.mcu.registers import McuFault, Register, RegisterFile, UnmodelledRegister


@pytest.mark.parametrize("mod,first,last", [
    (uart, ("BR", 0x00), ("RxRSTR", 0x20)),
    (i2c, ("CR", 0x00), ("ECCR", 0x1C)),
    (tim, ("ICAR", 0x00), ("SR", 0x1C)),
    (adc, ("CLR0", 0x00), ("D15", 0x8C)),
    (eic, ("ICR", 0x00), ("SIR63", 0x60 + 4 * 63)),
])
def test_register_maps_follow_the_st_73x_layout(mod, first, last):
    regs = {r.name: r.offset for r in mod.REGISTERS}
    assert regs[first[0]] == first[1]
    assert regs[last[0]] == last[1]
    offsets = [r.offset for r in mod.REGISTERS]
    assert len(set(offsets)) == len(offsets)


def test_adc_pending_and_mask_registers_sit_after_the_dma_gap():
    regs = {r.name: r.offset for r in adc.REGISTERS}
    assert (regs["DMAR"], regs["DMAE"], regs["PBR"], regs["IMR"], regs["D0"]) == (0x34, 0x44, 0x48, 0x4C, 0x50)


def test_unmodelled_registers_are_loud_on_read_and_write():
    rf = RegisterFile("UART0", 0, uart.REGISTERS)
    with pytest.raises(UnmodelledRegister, match="TOR"):
        rf.read("TOR")
    with pytest.raises(UnmodelledRegister, match="TOR"):
        rf.write(0x18, 5)


def test_access_rules_and_width_are_enforced():
    rf = RegisterFile("X", 0, (Register("A", 0, 8, 0x12, "rw"), Register("S", 4, 16, 0, "r"),
                              Register("W", 8, 16, 0, "w")))
    assert rf.read("A") == 0x12
    with pytest.raises(McuFault):
        rf.write("S", 1)
    with pytest.raises(McuFault):
        rf.read("W")
    with pytest.raises(McuFault):
        rf.write("A", 0x100)
    with pytest.raises(McuFault):
        rf.read("NOPE")


def test_fields_read_and_write_their_bits_only():
    rf = RegisterFile("TIM1", 0, tim.REGISTERS)
    rf.write("CR2", 0xAB00)
    rf.set_field("CR2", "CC", 31)
    assert rf.values["CR2"] == 0xAB1F
    assert rf.get_field("CR2", "CC") == 31
