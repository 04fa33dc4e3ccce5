"""hil/: the emulator meeting the outside world (docs/hil.md).

links.py (open_link: every UART endpoint), capture.py (the capture format and `quadhil capture`),
pacing.py (virtual time locked to the wall clock), uart_bridge.py (external bytes as UART
devices), hil_sensor.py (the HIL_SENSOR frame), hil_devices.py (SONAR/IR fed from outside),
bench.py (`quadhil hil`), board.py (`quadhil board`), replay.py (`quadhil replay`), decode.py
(`quadhil decode`), mavlink.py (the MAVLink bridge and .tlog).
"""
