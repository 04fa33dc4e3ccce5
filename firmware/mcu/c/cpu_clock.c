/* The ARM7TDMI's clock as a unicorn block hook: the C twin of firmware/mcu/arm7tdmi.py's
 * `cost_of`, `_block_cost` and `Arm7tdmi._on_block_py`, registered with libunicorn's
 * uc_hook_add so that no Python runs per executed basic block.
 *
 * Each basic block is costed once, the first time it starts, from its instruction words with
 * the ARM7TDMI's cycle classes (ARM DDI 0210C ch. 6, docs/mcu.md "The CPU"), and the cost kept
 * in a direct-mapped table (one slot per word of the flash, its alias at 0 and the RAM). At
 * every block start the hook adds the cost to the CPU's time and stops the emulation when the
 * time has reached the run's limit (the next scheduled event), when Python asked for a stop
 * (an MMIO access), or at a branch to itself. An interrupt due while CPSR.I is clear is taken
 * there, as the ARM7TDMI does between two instructions (arm7tdmi.py enter_irq), or, when the
 * state's irq_enter is 0, ends the run for Python to take it.
 *
 * The same state serves unicorn's virtual-TLB fill hook (qclk_tlb_fill): each page maps to
 * itself, the SRAM's data pages readable and writable but not executable (see there).
 *
 * libunicorn's functions come as pointers in the state (the Python binding's loaded library),
 * so this file needs neither unicorn's headers nor linking against it.
 */
#include <stdint.h>
#include <string.h>

#include "cpu_clock.h"

#define B_SELF 0xEAFFFFFEu
#define I_BIT 0x80u
#define MODE_IRQ 0x12u
#define IRQ_VECTOR 0x18u
#define IRQ_ENTRY_CYCLES 3     /* 2S + 1N (ARM DDI 0210C 6.18) */

static int popcount16(uint32_t x)
{
    int n = 0;
    for (x &= 0xFFFF; x; x &= x - 1)
        n++;
    return n;
}

/* MCLK cycles of one executed ARM instruction at 0 wait states (arm7tdmi.py cost_of, mul_m 4) */
int qclk_cost_of(uint32_t word)
{
    const int mul_m = 4;
    uint32_t op = (word >> 25) & 7;
    int rd_pc = ((word >> 12) & 0xF) == 15;
    if ((word & 0x0FFFFFF0u) == 0x012FFF10u)                  /* BX: 2S + 1N */
        return 3;
    if (op == 0 || op == 1) {
        if (op == 0 && (word & 0x0F0000F0u) == 0x00000090u) { /* multiplies */
            if (word & 0x00800000u)                           /* MULL / MLAL */
                return 1 + mul_m + 1 + ((word & 0x00200000u) ? 1 : 0);
            return 1 + mul_m + ((word & 0x00200000u) ? 1 : 0);
        }
        if (op == 0 && (word & 0x0FB00FF0u) == 0x01000090u)   /* SWP: 1S + 2N + 1I */
            return 4;
        if (op == 0 && (word & 0x0E000090u) == 0x00000090u)   /* LDRH/STRH/LDRSB/LDRSH */
            return (word & 0x00100000u) ? 3 : 2;
        if ((word & 0x0FBF0FFFu) == 0x010F0000u || (word & 0x0DB0F000u) == 0x0120F000u)
            return 1;                                         /* MRS / MSR: 1S */
        int c = 1;                                            /* data processing: 1S */
        if (op == 0 && (word & 0x10u))                        /* shift by a register: +1I */
            c += 1;
        if (rd_pc)                                            /* PC written: +1S + 1N */
            c += 2;
        return c;
    }
    if (op == 2 || op == 3) {                                 /* LDR / STR */
        if (word & 0x00100000u)
            return rd_pc ? 5 : 3;
        return 2;
    }
    if (op == 4) {                                            /* LDM / STM */
        int n = popcount16(word);
        if (word & 0x00100000u)
            return n + 2 + ((word & 0x8000u) ? 2 : 0);
        return (n - 1 > 0 ? n - 1 : 0) + 2;
    }
    if (op == 5)                                              /* B / BL: 2S + 1N */
        return 3;
    if (op == 7 && (word & 0x01000000u))                      /* SWI: 2S + 1N */
        return 3;
    return 1;
}

/* a block's slot code: ((total << 2) | kind) + 1; kind 0: no refund, 1: refund 2 (its last
 * instruction a conditional B), 2: an idle loop (a lone `b .`) */
int64_t qclk_block_code(const uint32_t *words, int64_t n, int64_t wait_states)
{
    if (n == 1 && words[0] == B_SELF)
        return (0 << 2 | 2) + 1;
    int64_t total = 0;
    for (int64_t i = 0; i < n; i++)
        total += qclk_cost_of(words[i]) + wait_states;
    uint32_t last = n ? words[n - 1] : 0;
    int kind = (((last >> 25) & 7) == 5 && (last >> 28) != 0xE) ? 1 : 0;
    return (total << 2 | kind) + 1;
}

static inline __attribute__((always_inline)) int32_t *slot_of(clock_state *s, uint64_t addr)
{
    uint64_t words = (uint64_t)s->flash_size / 4;
    if (addr < (uint64_t)s->flash_size)
        return s->cache + addr / 4;
    if (addr >= (uint64_t)s->flash_base && addr - (uint64_t)s->flash_base < (uint64_t)s->flash_size)
        return s->cache + words + (addr - (uint64_t)s->flash_base) / 4;
    if (addr >= (uint64_t)s->ram_base && addr - (uint64_t)s->ram_base < (uint64_t)s->ram_size)
        return s->cache + 2 * words + (addr - (uint64_t)s->ram_base) / 4;
    return 0;
}

static int64_t cost_block(clock_state *s, void *uc, uint64_t addr, uint32_t size)
{
    uint8_t raw[4096];
    uint32_t words[1024];
    int64_t n = size / 4;
    if (n > 1024)
        return -1;
    if (s->mem_read(uc, addr, raw, (uint64_t)n * 4) != 0)
        return -1;
    for (int64_t i = 0; i < n; i++)
        words[i] = (uint32_t)raw[4 * i] | (uint32_t)raw[4 * i + 1] << 8 | (uint32_t)raw[4 * i + 2] << 16 |
                   (uint32_t)raw[4 * i + 3] << 24;
    return qclk_block_code(words, n, s->wait_states);
}

/* qclk_on_block in full: every case (a stop, the limit, an interrupt due, a block not costed
 * yet, the idle loop) */
static __attribute__((noinline)) void on_block(clock_state *s, void *uc, uint64_t addr, uint32_t size)
{
    if (s->stop || s->t >= s->limit) {
        s->emu_stop(uc);
        return;
    }
    if (s->irq_due) {
        uint32_t cpsr = 0;     /* unicorn's ARM registers are 32-bit values */
        s->reg_read(uc, (int)s->cpsr_reg, &cpsr);
        if (!(cpsr & I_BIT)) {
            if (!s->irq_enter) {
                s->stop = STOP_IRQ;
                s->emu_stop(uc);
                return;
            }
            /* IRQ entry before this block's first instruction: IRQ mode (its banked SP and LR),
             * SPSR_irq = CPSR, I set, LR = return address + 4, PC at the vector; the block does
             * not run (unicorn resumes at the new PC) */
            uint32_t v = (cpsr & ~0x3Fu) | MODE_IRQ | I_BIT;
            s->reg_write(uc, (int)s->cpsr_reg, &v);
            v = cpsr;
            s->reg_write(uc, (int)s->spsr_reg, &v);
            v = (uint32_t)(addr + 4);
            s->reg_write(uc, (int)s->lr_reg, &v);
            v = IRQ_VECTOR;
            s->reg_write(uc, (int)s->pc_reg, &v);
            s->t += IRQ_ENTRY_CYCLES;
            s->prev_end = -1;
            s->irqs += 1;
            s->unmasked_at = s->t;
            return;
        }
    }
    if ((int64_t)addr == s->prev_end)
        s->t -= s->prev_refund;          /* the last block's conditional branch was not taken */
    int32_t *slot = slot_of(s, addr);
    int64_t code = slot ? *slot : 0;
    if (code == 0) {
        code = cost_block(s, uc, addr, size);
        if (code < 0) {
            s->stop = STOP_UNREADABLE;
            s->emu_stop(uc);
            return;
        }
        if (slot)
            *slot = (int32_t)code;
    }
    code -= 1;
    if ((code & 3) == 2) {
        s->stop = STOP_IDLE;
        s->emu_stop(uc);
        return;
    }
    s->t += code >> 2;
    s->block_pc = (int64_t)addr;
    s->prev_end = (int64_t)(addr + size);
    s->prev_refund = (code & 3) ? 2 : 0;
    s->blocks += 1;
}

/* unicorn.h's uc_tlb_entry, and its uc_mem_type and uc_prot values */
typedef struct {
    uint64_t paddr;
    int perms;
} tlb_entry;
enum { MEM_FETCH = 18, PROT_READ_WRITE = 3, PROT_ALL = 7 };

/* The permissions of the TLB entry for a `type` access of the page at vaddr (arm7tdmi.py
 * tlb_perms): every page maps to itself with all permissions, so the memory's own protection
 * decides every fault as the CPU's MMU-off fill did (a write to the flash, a fetch from the
 * SRAM, an access to nothing), except that a data access to the SRAM makes the page readable
 * and writable only. unicorn 2.1 sends every store to a RAM page whose TLB entry is
 * executable down its slow path (cputlb.c notdirty_write: two memory-region look-ups per
 * store), and the ARM's MMU-off fill makes every page executable. */
int qclk_tlb_perms(const clock_state *s, uint64_t vaddr, int type)
{
    if (type != MEM_FETCH && !s->ram_exec && vaddr >= (uint64_t)s->ram_base &&
        vaddr - (uint64_t)s->ram_base < (uint64_t)s->ram_size)
        return PROT_READ_WRITE;
    return PROT_ALL;
}

/* unicorn's UC_HOOK_TLB_FILL callback (UC_TLB_VIRTUAL mode), the clock state as user data */
_Bool qclk_tlb_fill(void *uc, uint64_t vaddr, int type, tlb_entry *result, void *user_data)
{
    (void)uc;
    result->paddr = vaddr;
    result->perms = qclk_tlb_perms((const clock_state *)user_data, vaddr, type);
    return 1;
}

/* unicorn's block hook, the clock state as user data. The usual block (no stop, before the
 * limit, no interrupt due, costed before, not the idle loop) is counted here without a call or
 * a stack frame: it is most of the 230k blocks of a simulated second; on_block does every
 * case, in the same order, so the cycles are the same. */
void qclk_on_block(void *uc, uint64_t addr, uint32_t size, void *user_data)
{
    clock_state *s = (clock_state *)user_data;
    if (!s->stop && s->t < s->limit && !s->irq_due) {
        int32_t *slot = slot_of(s, addr);
        int64_t code = slot ? (int64_t)*slot - 1 : -1;
        if (code >= 0 && (code & 3) != 2) {
            int64_t t = s->t;
            if ((int64_t)addr == s->prev_end)
                t -= s->prev_refund;     /* the last block's conditional branch was not taken */
            s->t = t + (code >> 2);
            s->block_pc = (int64_t)addr;
            s->prev_end = (int64_t)(addr + size);
            s->prev_refund = (code & 3) ? 2 : 0;
            s->blocks += 1;
            return;
        }
    }
    on_block(s, uc, addr, size);
}
