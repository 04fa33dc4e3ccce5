"""quadhil: emulator of the Bresciani (Lund 2008) quadrotor firmware, its board and its plant.

The import packages at the top of the repository each have one job:
  plant/        the thesis Newton-Euler and motor model, parameter set, effects
  peripherals/  the board's devices (MTi-G, SRF08, Sharp IR, RC receiver, power boards) and codecs
  firmware/     the STR730 model (on-chip blocks, scheduler) and the fixed-point flight controller
  hil/          links (serial, pty, TCP, captures), replay, bench HIL, MAVLink
  quadhil/      the command line and what the commands share (errors, tables, the time base)
"""

__version__ = "0.1.0"
