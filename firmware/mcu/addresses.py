"""The STR730 memory map as data: every block's base address and span, and the memories.

Transcribed from ST's STR73x standard peripheral library V1.0 (2005), `73x_map.h`, section
"Peripherals' Base addresses": APB at 0xFFFF8000, each APB block at an offset from it; FLASHR,
FLASHPR, CFG, PRCCU and ARB at their own addresses. The span of a block is the size of its
`<BLOCK>_TypeDef` structure in the same file (each 8/16-bit register padded to 32 bits). The test
tests/firmware/test_mcu_memory_map.py holds the same addresses transcribed a second time.

The memories are not in 73x_map.h: RAM at 0xA0000000 is the physical address Keil's STR73x
STARTUP.S gives ("the RAM is also accessible at its physical address 0xA0000000"); flash at
0x80000000 sits below the flash registers (FLASHR 0x80100000). Their sizes (16 KB RAM, 256 KB
flash) are the STR730's; docs/mcu.md lists them as choices.
"""

from __future__ import annotations

from typing import Final

APB: Final = 0xFFFF8000

# block instance -> (base address, span in bytes, ST type), in 73x_map.h's order
BLOCKS: dict[str, tuple[int, int, str]] = {
    "FLASHR": (0x80100000, 0x18, "FLASHR"),
    "FLASHPR": (0x8010DFB0, 0x10, "FLASHPR"),
    "CFG": (0x40000000, 0x38, "CFG"),
    "PRCCU": (0x60000000, 0x2C, "PRCCU"),
    "ARB": (0x20000000, 0x10, "ARB"),
    "I2C0": (APB + 0x400, 0x20, "I2C"),
    "I2C1": (APB + 0x800, 0x20, "I2C"),
    "TB0": (APB + 0x1800, 0x18, "TB"),
    "TB1": (APB + 0x1900, 0x18, "TB"),
    "TB2": (APB + 0x1A00, 0x18, "TB"),
    "UART0": (APB + 0x1C00, 0x24, "UART"),
    "UART1": (APB + 0x2000, 0x24, "UART"),
    "UART2": (APB + 0x1E00, 0x24, "UART"),
    "UART3": (APB + 0x2200, 0x24, "UART"),
    "WDG": (APB + 0x2400, 0x1C, "WDG"),
    "WUT": (APB + 0x2600, 0x18, "WUT"),
    "TIM0": (APB + 0x2800, 0x20, "TIM"),
    "TIM1": (APB + 0x2C00, 0x20, "TIM"),
    "TIM5": (APB + 0x3000, 0x20, "TIM"),
    "TIM6": (APB + 0x3080, 0x20, "TIM"),
    "TIM7": (APB + 0x3100, 0x20, "TIM"),
    "TIM8": (APB + 0x3180, 0x20, "TIM"),
    "TIM9": (APB + 0x3200, 0x20, "TIM"),
    "WIU": (APB + 0x3800, 0x14, "WIU"),
    "CAN0": (APB + 0x4400, 0x168, "CAN"),
    "CAN1": (APB + 0x4800, 0x168, "CAN"),
    "CAN2": (APB + 0x4C00, 0x168, "CAN"),
    "PWM0": (APB + 0x5000, 0x24, "PWM"),
    "PWM1": (APB + 0x5040, 0x24, "PWM"),
    "PWM2": (APB + 0x5080, 0x24, "PWM"),
    "PWM3": (APB + 0x50C0, 0x24, "PWM"),
    "PWM4": (APB + 0x5100, 0x24, "PWM"),
    "PWM5": (APB + 0x5140, 0x24, "PWM"),
    "GPIO0": (APB + 0x5400, 0x10, "GPIO"),
    "GPIO1": (APB + 0x5410, 0x10, "GPIO"),
    "GPIO2": (APB + 0x5420, 0x10, "GPIO"),
    "GPIO3": (APB + 0x5430, 0x10, "GPIO"),
    "GPIO4": (APB + 0x5440, 0x10, "GPIO"),
    "GPIO5": (APB + 0x5450, 0x10, "GPIO"),
    "GPIO6": (APB + 0x5460, 0x10, "GPIO"),
    "BSPI0": (APB + 0x5800, 0x18, "BSPI"),
    "BSPI1": (APB + 0x5C00, 0x18, "BSPI"),
    "BSPI2": (APB + 0x6000, 0x18, "BSPI"),
    "TIM2": (APB + 0x6400, 0x20, "TIM"),
    "TIM3": (APB + 0x6800, 0x20, "TIM"),
    "TIM4": (APB + 0x6C00, 0x20, "TIM"),
    "DMA0": (APB + 0x7000, 0x100, "DMA"),
    "DMA1": (APB + 0x7100, 0x100, "DMA"),
    "DMA2": (APB + 0x7200, 0x100, "DMA"),
    "DMA3": (APB + 0x7300, 0x100, "DMA"),
    "RTC": (APB + 0x7400, 0x28, "RTC"),
    "CMU": (APB + 0x7600, 0x28, "CMU"),
    "ADC": (APB + 0x7800, 0x90, "ADC"),
    "EIC": (APB + 0x7C00, 0x160, "EIC"),
}

BASE: dict[str, int] = {name: b[0] for name, b in BLOCKS.items()}

# memories: name -> (base, size in bytes, writable from the bus)
MEMORIES: dict[str, tuple[int, int, bool]] = {
    "FLASH": (0x80000000, 256 * 1024, False),
    "RAM": (0xA0000000, 16 * 1024, True),
}
