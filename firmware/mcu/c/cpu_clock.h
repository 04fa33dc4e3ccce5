/* The CPU's clock state, shared by the clock hook (cpu_clock.c), the slice's C calls
 * (core_module.c) and Python (firmware/mcu/arm7tdmi.py ClockState: every field 8 bytes, in
 * this order). */
#ifndef QUADHIL_CPU_CLOCK_H
#define QUADHIL_CPU_CLOCK_H
#include <stdint.h>

typedef int (*emu_stop_fn)(void *uc);
typedef int (*reg_read_fn)(void *uc, int regid, void *value);
typedef int (*mem_read_fn)(void *uc, uint64_t address, void *bytes, uint64_t size);
typedef int (*reg_write_fn)(void *uc, int regid, const void *value);

/* stop reasons; the Python side names them (arm7tdmi.py STOP_NAMES) */
enum { STOP_NONE = 0, STOP_IRQ = 1, STOP_IDLE = 2, STOP_UNREADABLE = 3 };

typedef struct {
    int64_t t;             /* the CPU's time, MCLK cycles */
    int64_t limit;         /* blocks start while t < limit */
    int64_t prev_end;      /* the address after the last block started (-1: none) */
    int64_t prev_refund;   /* its refund if the next block starts there (a B not taken) */
    int64_t blocks;        /* blocks started */
    int64_t stop;          /* 0 running, else the reason the run ends before the next block */
    int64_t irq_due;       /* an interrupt waits: stop as soon as CPSR.I is clear */
    int64_t wait_states;   /* flash wait states added to each instruction fetch */
    int64_t cpsr_reg;      /* unicorn's register id of CPSR */
    int64_t flash_base, flash_size, ram_base, ram_size;
    int32_t *cache;        /* (flash_size / 4) * 2 + ram_size / 4 slots: 0 unknown, else code + 1 */
    emu_stop_fn emu_stop;
    reg_read_fn reg_read;
    mem_read_fn mem_read;
    int64_t irq_enter;     /* take a due interrupt in the hook (1) or stop for Python to (0) */
    int64_t irqs;          /* interrupts taken in the hook */
    int64_t unmasked_at;   /* t just after the last one taken (CPSR.I was clear) */
    int64_t spsr_reg, lr_reg, pc_reg;
    reg_write_fn reg_write;
    int64_t ram_exec;      /* the SRAM holds code (an ELF segment executes there) */
    int64_t block_pc;      /* the address of the block running (a fault inside it names it) */
} clock_state;

#endif
