"""EIC: entry latency, strict-priority nesting, equal priority waits, masked channels pend."""

from firmware.mcu.eic import IRQ_CHANNELS, Eic

LAT = 40


def make():
    e = Eic(latency_cycles=LAT)
    e.enable_irq()
    e.configure(IRQ_CHANNELS["UART1"], 4)
    e.configure(IRQ_CHANNELS["UART0"], 10)
    e.configure(IRQ_CHANNELS["ADC"], 4)
    return e


def test_an_isr_enters_after_the_latency():
    e = make()
    assert e.irq(1000, IRQ_CHANNELS["UART0"], 100) == (1000 + LAT, 1000 + LAT + 100)


def test_a_higher_priority_request_preempts_and_stretches_the_running_isr():
    e = make()
    lo = e.irq(0, IRQ_CHANNELS["UART1"], 500)           # runs [0, 540)
    hi = e.irq(100, IRQ_CHANNELS["UART0"], 200)         # preempts at 100
    assert hi == (100 + LAT, 100 + LAT + 200)
    assert e.preemptions == 1 and e.max_nesting == 2
    # the low ISR lost LAT + 200 cycles: CPU busy in ISRs over [0, 1000) is 540 + 240
    assert e.busy_between(0, 1000) == (lo[1] - 0) + (LAT + 200)


def test_equal_or_lower_priority_waits_for_the_running_isr_to_return():
    e = make()
    first = e.irq(0, IRQ_CHANNELS["UART1"], 500)
    same = e.irq(100, IRQ_CHANNELS["ADC"], 50)         # same priority 4: no nesting
    assert same[0] == first[1] + LAT
    low_after_high = make()
    hi = low_after_high.irq(0, IRQ_CHANNELS["UART0"], 300)
    lo = low_after_high.irq(10, IRQ_CHANNELS["UART1"], 30)
    assert lo[0] == hi[1] + LAT


def test_a_masked_channel_is_left_pending_and_not_serviced():
    e = make()
    ch = IRQ_CHANNELS["I2C0ITDDC"]                      # never configured
    assert e.irq(0, ch, 10) is None
    assert e.regs.values["IPR1"] >> (ch - 32) & 1


def test_priorities_live_in_the_sir_registers():
    e = make()
    assert e.regs.read(f"SIR{IRQ_CHANNELS['UART0']}") & 0xF == 10
    assert e.regs.read("IER1") >> (IRQ_CHANNELS["UART0"] - 32) & 1


def test_an_isr_train_is_accounted_like_its_isrs_one_by_one():
    a, b = make(), make()
    for k in range(19):
        a.account(1000 + k * 5120, 120)
    b.account_train(1000, 5120, 19, 120)
    for lo, hi in ((0, 10**6), (3000, 9000), (1000, 1001), (1159, 1161), (6120, 6121), (50_000, 96_000)):
        assert a.busy_between(lo, hi) == b.busy_between(lo, hi), (lo, hi)
    assert a.isr_cycles_total == b.isr_cycles_total == 19 * (120 + LAT)
