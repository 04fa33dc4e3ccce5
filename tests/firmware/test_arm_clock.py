"""The CPU's clock (firmware/mcu/arm7tdmi.py, firmware/mcu/c/cpu_clock.c): the C block hook counts
the same cycles as its Python twin, to the cycle, on hand-encoded programs and on the shipped
firmware flying the default scenario (with the C MMIO callbacks of firmware/mcu/c/mmio.c and the
slice's C calls of firmware/mcu/c/core_module.c against the Python ones); an MMIO callback's
exception ends the run and is raised."""

from __future__ import annotations

import pytest
from unicorn import arm_const as A

from firmware.mcu import arm7tdmi
from firmware.mcu.arm7tdmi import FLASH_BASE
from tests.firmware._arm import cpu_with

SUBS_R0_1 = 0xE2500001      # subs r0, r0, #1
BNE_BACK1 = 0x1AFFFFFD      # bne (back to the subs)
B_SELF = 0xEAFFFFFE         # b .
LDR_R1_R2 = 0xE5921000      # ldr r1, [r2]
MOV_R2_APB = 0xE3A024FF     # mov r2, #0xFF000000
MMIO = 0xFF000000


class _NoC:
    """A CLOCK loader without a C compiler: the Python hook runs."""

    why_not = "no C clock (test)"

    def get(self) -> None:
        return None


@pytest.fixture(params=["C", "Python"])
def clock(request, monkeypatch):
    if request.param == "C":
        if arm7tdmi.CLOCK.get() is None:
            pytest.skip(f"no C clock: {arm7tdmi.CLOCK.why_not}")
    else:
        monkeypatch.setattr(arm7tdmi, "CLOCK", _NoC())
    return request.param



def test_the_c_clock_costs_every_word_of_the_corpus_as_cost_of():
    lib = arm7tdmi.CLOCK.get()
    if lib is None:
        pytest.skip(f"no C clock: {arm7tdmi.CLOCK.why_not}")
    assert arm7tdmi._check_clock(lib) is None


def test_both_clocks_count_a_loop_to_the_cycle_and_stop_at_the_limit_and_the_idle_loop(clock):
    cpu = cpu_with([SUBS_R0_1, BNE_BACK1, B_SELF])          # loop: subs r0, #1; bne loop; b .
    assert (cpu.clock_lib is not None) == (clock == "C")
    cpu.set_reg(0, 1 << 30)
    assert cpu.run(1000) == "limit"
    assert cpu.t == 1000 and cpu.instr_blocks == 250   # 250 iterations of subs 1 + bne 3
    cpu.set_reg(0, 3)
    cpu.uc.reg_write(A.UC_ARM_REG_PC, FLASH_BASE)
    assert cpu.run(2000) == "idle"
    # 2 more taken (4 each), the last not taken (subs 1 + bne 1: the refund of 2), then b .
    assert cpu.t == 1000 + 4 + 4 + 2 and cpu.instr_blocks == 253


def test_an_exception_in_an_mmio_callback_ends_the_run_and_is_raised(clock):
    cpu = cpu_with([MOV_R2_APB, LDR_R1_R2, B_SELF])

    def access(addr: int, size: int, value: int | None, t: int) -> int:
        raise ValueError(f"refused 0x{addr:08X}")

    cpu.add_mmio(MMIO, 0x1000, access)
    with pytest.raises(ValueError, match="0xFF000000"):
        cpu.run(10_000)


def test_the_c_mmio_callbacks_pass_their_check_and_an_exception_ends_the_run():
    lib = arm7tdmi.MMIO.get()
    if lib is None:
        pytest.skip(f"no C MMIO callbacks: {arm7tdmi.MMIO.why_not}")
    assert arm7tdmi._check_mmio(lib) is None
    cpu = cpu_with([MOV_R2_APB, LDR_R1_R2, B_SELF])
    seen = []

    def access(addr: int, size: int, value: int | None, t: int) -> int:
        seen.append((addr, size, value, t))
        raise ValueError(f"refused 0x{addr:08X}")

    cpu.add_mmio(MMIO, 0x1000, access, wait_states=1)
    with pytest.raises(ValueError, match="0xFF000000"):
        cpu.run(10_000)
    assert seen == [(MMIO, 4, None, seen[0][3])] and cpu.t >= seen[0][3] > 0


def test_the_c_slice_calls_pass_their_check_and_a_callbacks_exception_still_ends_the_run(monkeypatch):
    mod = arm7tdmi.CORE.get()
    if mod is None:
        pytest.skip(f"no C slice calls: {arm7tdmi.CORE.why_not}")
    assert arm7tdmi._check_core(mod) is None
    for core in ("C", "Python"):
        if core == "Python":
            monkeypatch.setattr(arm7tdmi, "CORE", _NoC())
        cpu = cpu_with([MOV_R2_APB, LDR_R1_R2, B_SELF])
        assert isinstance(cpu.core, arm7tdmi._PyCore) == (core == "Python")

        def access(addr: int, size: int, value: int | None, t: int) -> int:
            cpu.request_stop("wfi")                       # a stop asked before the exception
            raise ValueError(f"refused 0x{addr:08X}")

        cpu.add_mmio(MMIO, 0x1000, access)
        code = cpu.core.run(10_000, -1)
        assert code == cpu.stop_code("fault")              # not "wfi": the slice's quick look sees it
        with pytest.raises(ValueError, match="0xFF000000"):
            cpu.finish(code)


def test_the_c_and_python_clocks_fly_the_shipped_firmware_to_the_same_cycle(monkeypatch):
    from quadhil.arm_emulation import ArmEmulation
    from quadhil.run import ReferenceSchedule
    from quadhil.scenario import load_scenario

    if arm7tdmi.CLOCK.get() is None:
        pytest.skip(f"no C clock: {arm7tdmi.CLOCK.why_not}")
    sc = load_scenario("default")
    out = []
    for python in (False, True):
        if python:                      # the clock, the MMIO callbacks and the slice's calls, all Python
            monkeypatch.setattr(arm7tdmi, "CLOCK", _NoC())
            monkeypatch.setattr(arm7tdmi, "MMIO", _NoC())
            monkeypatch.setattr(arm7tdmi, "CORE", _NoC())
        emu = ArmEmulation(references=ReferenceSchedule(sc), initial=sc.initial, seed=0)
        assert (emu.machine.cpu.clock_lib is None) == python
        assert isinstance(emu.machine.cpu.core, arm7tdmi._PyCore) == (python or arm7tdmi.CORE.get() is None)
        rows = emu.run(0.5)
        out.append((emu.machine.counters(), list(emu.board.trace), emu.machine.pwm_codes, repr(rows)))
    assert out[0][0]["cpu_blocks"] > 10_000 and out[0][0]["irqs_taken"] > 100
    assert out[0] == out[1]


def test_a_due_irq_is_taken_by_the_block_hook_as_the_arm7tdmi_enters_it(clock):
    words = [0] * 16 + [0xE3A00005, B_SELF]                # mov r0, #5; b . at 0x40
    words[6] = B_SELF                                       # the IRQ vector, 0x18: b .
    cpu = cpu_with(words)
    cpu.uc.reg_write(A.UC_ARM_REG_CPSR, arm7tdmi.MODE_SYS)   # IRQs enabled
    cpu.uc.reg_write(A.UC_ARM_REG_PC, FLASH_BASE + 0x40)
    cpu.clock.irq_enter = 1
    cpu.irq_due = True
    assert cpu.run(10_000) == "idle"                        # in the handler's b .
    assert cpu.cpsr & 0x1F == arm7tdmi.MODE_IRQ and cpu.irq_masked
    assert cpu.uc.reg_read(A.UC_ARM_REG_SPSR) == arm7tdmi.MODE_SYS
    assert cpu.reg(14) == FLASH_BASE + 0x44                 # the interrupted instruction + 4
    assert cpu.reg(0) == 0                                  # the block at 0x40 did not run
    assert cpu.t == 3 and cpu.clock.irqs == 1 and cpu.clock.unmasked_at == 3
