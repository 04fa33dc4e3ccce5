"""The task model's assumed costs, measured on a firmware binary flying the emulated STR730.

The task model (firmware/tasks.py, firmware/str730_board.py) charges fixed costs for the control
phase, the telemetry frame's preparation, each ISR and the interrupt latency; its defaults are
what the shipped binary measured over a 60 s default flight (CALIBRATE_COMMAND). `measured` reads
them from a flown ArmEmulation, `in_use` from a task-model Emulation, by the same names:
bench/bench_arm.py prints the two side by side, and tests/firmware/test_arm_flight.py fails when
a firmware build moves a cost away from the defaults.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

CALIBRATE_COMMAND = "python bench/bench_arm.py --calibrate --seconds 60"
# where the defaults live, for the message that asks for a recalibration
DEFAULTS_AT = ("firmware/tasks.py TaskConfig (ctrl_cost_cycles, pc_prep_cycles) and firmware/str730_board.py "
               "(UART0_RX_ISR_CYCLES, UART1_TX_ISR_CYCLES, I2C_ISR_CYCLES, ADC_ISR_CYCLES, EIC_LATENCY_CYCLES)")


def measured(arm: Any) -> dict[str, float]:
    """What a flown ArmEmulation's binary took, in MCLK cycles: the control phase (ctrl_start to
    ctrl_end) mean and max, the frame preparation (ctrl_end to pc_start) mean, each ISR's mean
    time (IVR read to end of interrupt) and the interrupt latency (line high to the IVR read)
    mean over every interrupt, and its most frequent value: an interrupt into the idle CPU (in
    WFI), the same cycle count each time."""
    tr = arm.board.trace
    s, e = tr.by_cycle("ctrl_start"), tr.by_cycle("ctrl_end")
    ctrl = [e[k] - s[k] for k in s if k in e]
    p = tr.by_cycle("pc_start")
    prep = [p[k] - e[k] for k in e if k in p]
    isr = arm.machine.isr_costs()
    lat = [x for per_line in arm.machine.eic.latency.values() for x in per_line]
    return {
        "ctrl_cost_cycles": sum(ctrl) / len(ctrl), "ctrl_cost_max_cycles": max(ctrl),
        "pc_prep_cycles": sum(prep) / len(prep),
        "uart0_rx_isr_cycles": isr.get("UART0", {}).get("isr_mean", 0.0),
        "uart1_isr_cycles": isr.get("UART1", {}).get("isr_mean", 0.0),
        "i2c_isr_cycles": isr.get("I2C0ITDDC", {}).get("isr_mean", 0.0),
        "adc_isr_cycles": isr.get("ADC", {}).get("isr_mean", 0.0),
        # mean and mode from the same samples: every interrupt's measured latency
        "eic_latency_cycles": sum(lat) / len(lat) if lat else 0.0,
        "eic_latency_mode_cycles": Counter(lat).most_common(1)[0][0] if lat else 0,
    }


def in_use(task: Any) -> dict[str, int]:
    """The costs a task-model Emulation flies with, by measured()'s names."""
    b, fw = task.board, task.board.firmware
    return {"ctrl_cost_cycles": fw.ctrl_cost, "pc_prep_cycles": fw.pc_prep,
            "uart0_rx_isr_cycles": b.uart["UART0"].rx_isr_cycles, "uart1_isr_cycles": b.uart["UART1"].tx_isr_cycles,
            "i2c_isr_cycles": b.i2c.isr_cycles, "adc_isr_cycles": b.adc.isr_cycles,
            "eic_latency_cycles": b.eic.latency_cycles}
