"""Pieces of the fixed-point flight controller: constants and tables (consts), the enhanced PID
(pid), the height estimate (height: IR lookup, MIXER, tilt), the output chain (output).
The controller itself, which wires them with the modes and failsafes, is firmware.controller."""
