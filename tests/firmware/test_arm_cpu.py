"""The ARM7TDMI core (firmware/mcu/arm7tdmi.py): cycle classes, idle detection, IRQ entry as
the ARM7TDMI does it, budgets up to the next event. Programs are hand-encoded ARM words
(ARM Architecture Reference Manual encodings), placed in the flash and run."""

from __future__ import annotations

import struct

import pytest
from unicorn import arm_const as A

from firmware.arm_machine import SHIPPED_ELF
from firmware.mcu.arm7tdmi import (FLASH_BASE, I_BIT, MODE_IRQ, MODE_SVC, MODE_SYS, RAM_BASE, Arm7tdmi,
                                   CpuFault, Elf, cost_of)
from tests.firmware._arm import cpu_with

MOV_R0_5 = 0xE3A00005       # mov r0, #5
SUBS_R0_1 = 0xE2500001      # subs r0, r0, #1
BNE_BACK1 = 0x1AFFFFFD      # bne (back to the subs)
B_SELF = 0xEAFFFFFE         # b .
LDR_R1_R2 = 0xE5921000      # ldr r1, [r2]
STR_R1_R2 = 0xE5821000      # str r1, [r2]
LDMIA_4 = 0xE892000F        # ldmia r2, {r0-r3}
STMIA_4 = 0xE882000F        # stmia r2, {r0-r3}
MUL = 0xE0000291            # mul r0, r1, r2
UMULL = 0xE0810392          # umull r0, r1, r2, r3
ADD_REG_SHIFT = 0xE0800311  # add r0, r0, r1, lsl r3



def test_cycle_classes_are_the_arm7tdmi_trm_counts():
    # TRM ch. 6: data processing 1S, register shift +1I; LDR 1S+1N+1I; STR 2N; B 2S+1N;
    # LDM nS+1N+1I; STM (n-1)S+2N; MUL 1S+mI (m = 4: the worst case); MULL 1S+(m+1)I
    assert cost_of(MOV_R0_5) == 1
    assert cost_of(ADD_REG_SHIFT) == 2
    assert cost_of(LDR_R1_R2) == 3
    assert cost_of(STR_R1_R2) == 2
    assert cost_of(B_SELF) == 3
    assert cost_of(LDMIA_4) == 4 + 2
    assert cost_of(STMIA_4) == 3 + 2
    assert cost_of(MUL) == 1 + 4
    assert cost_of(UMULL) == 1 + 5
    assert cost_of(0xE1A0F00E) == 3           # mov pc, lr: +1S +1N


def test_a_counted_loop_takes_its_cycles_and_an_idle_branch_ends_the_run():
    # mov r0, #5; loop: subs r0, r0, #1; bne loop; b .
    cpu = cpu_with([MOV_R0_5, SUBS_R0_1, BNE_BACK1, B_SELF])
    assert cpu.run(10_000) == "idle"
    # mov 1 + 4 taken iterations (subs 1 + bne 3) + the last (subs 1 + bne not taken 1)
    assert cpu.t == 1 + 4 * 4 + 2
    assert cpu.reg(0) == 0
    assert cpu.pc == FLASH_BASE + 12


def test_a_run_stops_at_its_limit_within_one_block():
    cpu = cpu_with([SUBS_R0_1, BNE_BACK1 + 1, B_SELF])   # bne to itself-1: subs/bne forever with r0 != 0
    cpu.set_reg(0, 1 << 30)
    cpu.uc.reg_write(A.UC_ARM_REG_PC, FLASH_BASE)
    assert cpu.run(1000) == "limit"
    assert 1000 <= cpu.t < 1000 + 8


def test_an_irq_enters_irq_mode_with_banked_lr_and_spsr_at_the_vector():
    cpu = cpu_with([B_SELF])
    uc = cpu.uc
    uc.reg_write(A.UC_ARM_REG_CPSR, MODE_SYS)              # IRQs enabled, System mode
    uc.reg_write(A.UC_ARM_REG_SP, RAM_BASE + 0x1000)
    uc.reg_write(A.UC_ARM_REG_LR, 0x1234)
    uc.reg_write(A.UC_ARM_REG_PC, FLASH_BASE)
    cpu.enter_irq()
    assert cpu.cpsr & 0x1F == MODE_IRQ and cpu.cpsr & I_BIT
    assert cpu.pc == 0x18
    assert cpu.reg(14) == FLASH_BASE + 4                   # return address + 4 (subs pc, lr, #4)
    assert uc.reg_read(A.UC_ARM_REG_SPSR) == MODE_SYS
    uc.reg_write(A.UC_ARM_REG_CPSR, MODE_SYS)
    assert cpu.reg(14) == 0x1234 and cpu.reg(13) == RAM_BASE + 0x1000   # System's registers untouched


def test_a_fetch_from_nowhere_is_a_prefetch_abort_with_its_address():
    cpu = cpu_with([0xE3A0F203])                                # mov pc, #0x30000000
    with pytest.raises(CpuFault) as e:
        cpu.run(1000)
    assert e.value.kind == "prefetch abort"
    assert "0x30000000" in str(e.value)


def test_reset_starts_in_svc_mode_with_interrupts_masked_at_the_flash_alias():
    cpu = Arm7tdmi()
    cpu.reset()
    assert cpu.pc == 0 and cpu.cpsr & 0x1F == MODE_SVC and cpu.irq_masked


def _elf_with_ram_code(executable: bool) -> Elf:
    """The shipped ELF, its .data segment (at the SRAM) marked executable or not."""
    data = bytearray(SHIPPED_ELF.read_bytes())
    phoff = struct.unpack_from("<I", data, 0x1C)[0]
    phentsize, phnum = struct.unpack_from("<HH", data, 0x2A)
    for i in range(phnum):
        at = phoff + i * phentsize
        if struct.unpack_from("<I", data, at + 8)[0] == RAM_BASE:          # p_vaddr
            flags = struct.unpack_from("<I", data, at + 24)[0]
            struct.pack_into("<I", data, at + 24, flags | 1 if executable else flags & ~1)   # PF_X
    return Elf(bytes(data))


@pytest.mark.parametrize("executable", [False, True])
def test_the_sram_executes_only_when_the_elf_puts_code_there(executable):
    elf = _elf_with_ram_code(executable)
    assert elf.ram_code == executable
    cpu = Arm7tdmi()
    cpu.load(elf)
    cpu.patch_flash(FLASH_BASE, struct.pack("<2I", 0xE3A024A0, 0xE1A0F002))   # mov r2, #0xA0000000; mov pc, r2
    cpu.write_mem(RAM_BASE, struct.pack("<I", B_SELF))
    cpu.reset()
    cpu.uc.reg_write(A.UC_ARM_REG_PC, FLASH_BASE)
    if executable:
        assert cpu.run(1000) == "idle" and cpu.pc == RAM_BASE
    else:
        with pytest.raises(CpuFault) as e:
            cpu.run(1000)
        assert e.value.kind == "prefetch abort" and "0xA0000000" in str(e.value)
