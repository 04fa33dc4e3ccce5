"""The STR730's on-chip blocks the flight firmware uses, one module per block (ST STR73x names).

registers.py declares the register-table machinery; uart.py, i2c.py, adc.py, tim.py and eic.py
each declare their block's registers as data and add the behaviour on the scheduler's integer
time base. docs/mcu.md describes the blocks, their timing and the pin table (firmware/pins.py).
"""
