"""C integer semantics of the ARM7 (GCC, 32-bit int, 64-bit long long), one helper per operation.

The flight controller is written in integers exactly as its C (firmware/c/controller.c) computes
them, so that the Python and the C agree bit for bit. Python ints are unbounded; each helper
below narrows a result the way the C statement it mirrors would:

| helper | C it mirrors | note |
|---|---|---|
| `sat32(x)` | `qc_sat32((int64_t)x)` | clamp to int32; used where the C stores an int64 into an int32 |
| `sat(x, lo, hi)` | `qc_sat(x, lo, hi)` | clamp to a range (limits, clamps) |
| `wrap32(x)` | `(int32_t)(uint32_t)x` | two's-complement wrap; only counters wrap |
| `wrapu32(x)` | `(uint32_t)x` | unsigned wrap (cycle counter) |
| `asr(x, n)` | `qc_asr64(x, n)` | arithmetic right shift = floor(x / 2^n), written portably in C |
| `div_trunc(a, b)` | `a / b` | C99 6.5.5: the quotient truncates toward zero |
| `mod_trunc(a, b)` | `a % b` | C99: sign of the dividend, `a == (a/b)*b + a%b` |
| `mul64(a, b)` | `(int64_t)a * b` | an int32 x int32 product never overflows int64 |

C99 leaves `>>` of a negative value implementation-defined (GCC on ARM shifts arithmetically);
the C reference therefore spells it `x >= 0 ? x >> n : ~(~x >> n)`, which is floor division by
2^n on any compiler, and `asr` here is the same function.
"""

from __future__ import annotations

INT32_MIN = -(1 << 31)
INT32_MAX = (1 << 31) - 1
INT64_MIN = -(1 << 63)
INT64_MAX = (1 << 63) - 1
UINT32_MASK = (1 << 32) - 1


def sat32(x: int) -> int:
    """Saturate to the int32 range (the C helper qc_sat32 on an int64)."""
    if x > INT32_MAX:
        return INT32_MAX
    if x < INT32_MIN:
        return INT32_MIN
    return x


def sat(x: int, lo: int, hi: int) -> int:
    """Clamp x to [lo, hi] (qc_sat); lo <= hi is the caller's promise."""
    if x > hi:
        return hi
    if x < lo:
        return lo
    return x


def wrap32(x: int) -> int:
    """Two's-complement wrap to int32, as (int32_t)(uint32_t)x in C."""
    x &= UINT32_MASK
    return x - (1 << 32) if x & 0x80000000 else x


def wrapu32(x: int) -> int:
    """Unsigned 32-bit wrap, as (uint32_t)x."""
    return x & UINT32_MASK


def asr(x: int, n: int) -> int:
    """Arithmetic right shift: floor(x / 2^n). Python's >> on ints is exactly this."""
    return x >> n


def div_trunc(a: int, b: int) -> int:
    """C99 integer division: truncates toward zero (Python's // floors). b != 0."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def mod_trunc(a: int, b: int) -> int:
    """C99 %: the remainder has the sign of the dividend, a == div_trunc(a,b)*b + mod_trunc(a,b)."""
    return a - div_trunc(a, b) * b


def mul64(a: int, b: int) -> int:
    """(int64_t)a * b for int32 a, b: exact, never overflows int64."""
    return a * b


def in_int32(x: int) -> bool:
    return INT32_MIN <= x <= INT32_MAX
