"""The one owner of "now": next-event scheduling on integer MCLK cycles.

Every model time is an int count of MCLK cycles (quadbase/timebase.py). Nothing is simulated
cycle by cycle: each block computes the instant of its next event (a byte complete on a UART,
an I2C bit-phase boundary, an ADC end of conversion, a task finishing) and posts it here; the
loop jumps straight from one event to the next. Events at the same instant run in the order they
were posted (a sequence number breaks ties), so a run is deterministic.

Hot path notes: events sit in a binary heap (heapq's layout and algorithm), callbacks are
bound methods taking (t, arg); cancellation is lazy (a cancelled sequence number is skipped
when popped). Compiled, an event is an `Event` (its t and seq native ints: one object, where a
tuple holds two boxed ints) and the heap is sifted by this module's own typed copy of heapq's
push and pop, comparing (t, seq) natively; pure Python keeps tuples and heapq's C (which
compares them through the generic rich comparison: an `Event` would need a Python `__lt__`).
The keys are unique (seq), so both give the same order.
"""

from __future__ import annotations

import copy
import types
from heapq import heappop, heappush
from typing import Any, Callable, Final, TypeVar

from mypy_extensions import mypyc_attr

Callback = Callable[[int, Any], None]
T = TypeVar("T")


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Event:
    """One pending event of the compiled scheduler: fn(t, arg) at t, posted as number seq."""

    __slots__ = ("t", "seq", "fn", "arg")

    def __init__(self, t: int, seq: int, fn: Callback, arg: Any) -> None:
        self.t: int = t
        self.seq: int = seq
        self.fn: Callback = fn
        self.arg: Any = arg


def _sift_down(heap: list[Event], pos: int, item: Event) -> None:
    """heapq's _siftdown: `item` moves from `pos` towards the root past every larger parent,
    comparing (t, seq)."""
    t = item.t
    seq = item.seq
    while pos > 0:
        parentpos = (pos - 1) >> 1
        parent = heap[parentpos]
        pt = parent.t
        if t < pt or (t == pt and seq < parent.seq):
            heap[pos] = parent
            pos = parentpos
            continue
        break
    heap[pos] = item


def heap_push(heap: list[Event], item: Event) -> None:
    """heapq.heappush, comparing (t, seq)."""
    heap.append(item)
    _sift_down(heap, len(heap) - 1, item)


def heap_pop(heap: list[Event]) -> Event:
    """heapq.heappop (its _siftup: the smaller child moves up to a leaf, then _siftdown)."""
    last = heap.pop()
    if not heap:
        return last
    ret = heap[0]
    end = len(heap)
    pos = 0
    child = 1
    while child < end:
        right = child + 1
        if right < end:
            a = heap[child]
            b = heap[right]
            ta = a.t
            tb = b.t
            if ta > tb or (ta == tb and a.seq > b.seq):   # not a < b (the keys are unique)
                child = right
        heap[pos] = heap[child]
        pos = child
        child = 2 * pos + 1
    _sift_down(heap, pos, last)
    return ret


# compiled (mypyc makes this module's functions builtins): Events in the typed heap; pure
# Python: (t, seq, fn, arg) tuples in heapq's C
NATIVE_HEAP: Final = not isinstance(heap_push, types.FunctionType)


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)   # Emulation.snapshot deep-copies it
class Scheduler:
    """A heap of events (t, seq, callback, arg): Events compiled, tuples pure. `now` only moves
    forward."""

    __slots__ = ("now", "_heap", "_seq", "_cancelled", "events_run", "limit", "_push", "_pop")

    def __init__(self, start: int = 0) -> None:
        self.now: int = start
        self._heap: list[Any] = []       # Events (NATIVE_HEAP) or (t, seq, fn, arg) tuples
        self._seq: int = 0
        self._cancelled: set[int] = set()
        self.events_run: int = 0
        self.limit: int = start       # end of the current run_until: no event past it may run
        # pure Python: heapq's functions as attributes (an attribute read is cheaper than the
        # module-global lookup of each call); compiled, the typed copies are called directly
        self._push: Callable[[list[Any], Any], None] = heappush
        self._pop: Callable[[list[Any]], Any] = heappop

    def at(self, t: int, fn: Callback, arg: Any = None) -> int:
        """Run fn(t, arg) at cycle t (>= now). Returns a handle for cancel()."""
        if t < self.now:
            raise ValueError(f"event at t={t} is in the past (now={self.now})")
        seq = self._seq + 1
        self._seq = seq
        if NATIVE_HEAP:
            heap_push(self._heap, Event(t, seq, fn, arg))
        else:
            self._push(self._heap, (t, seq, fn, arg))
        return seq

    @property
    def posted(self) -> int:
        """How many events have been posted so far: while it stands still, next_time() can only
        have moved later (a caller that holds a bound from it need not ask again)."""
        return self._seq

    def after(self, delay: int, fn: Callback, arg: Any = None) -> int:
        return self.at(self.now + delay, fn, arg)

    def cancel(self, handle: int) -> None:
        self._cancelled.add(handle)

    def next_time(self) -> int | None:
        """Time of the earliest pending event (cancelled ones discarded), or None."""
        self._drop_cancelled()
        heap = self._heap
        if not heap:
            return None
        if NATIVE_HEAP:
            first: Event = heap[0]
            return first.t
        t: int = heap[0][0]
        return t

    def _drop_cancelled(self) -> None:
        """Pop the cancelled events at the top of the heap."""
        heap = self._heap
        cancelled = self._cancelled
        if not cancelled:
            return
        if NATIVE_HEAP:
            while heap:
                first: Event = heap[0]
                if first.seq not in cancelled:
                    break
                cancelled.discard(heap_pop(heap).seq)
        else:
            while heap and heap[0][1] in cancelled:
                cancelled.discard(heappop(heap)[1])

    def run_until(self, t_end: int) -> None:
        """Run every event with t <= t_end, in time order; leave now = t_end."""
        heap = self._heap
        cancelled = self._cancelled
        self.limit = t_end
        n = 0
        if NATIVE_HEAP:
            while heap:
                first: Event = heap[0]
                if first.t > t_end:
                    break
                ev = heap_pop(heap)
                if cancelled and ev.seq in cancelled:
                    cancelled.discard(ev.seq)
                    continue
                t = ev.t
                self.now = t
                ev.fn(t, ev.arg)
                n += 1
        else:
            pop = self._pop
            while heap and heap[0][0] <= t_end:
                t, seq, fn, arg = pop(heap)
                if cancelled and seq in cancelled:
                    cancelled.discard(seq)
                    continue
                self.now = t
                fn(t, arg)
                n += 1
        self.events_run += n
        if t_end > self.now:
            self.now = t_end

    def horizon(self) -> int:
        """The earliest instant something else may happen: the next event, or the run's end.
        A block may process its own stream of timed items (a UART's incoming bytes) in a batch
        up to, but not including, this instant: nothing can change in between."""
        self._drop_cancelled()
        heap = self._heap
        limit = self.limit
        if heap:
            if NATIVE_HEAP:
                first: Event = heap[0]
                nt = first.t
            else:
                nt = heap[0][0]
            if nt <= limit:
                return nt
        return limit + 1

    def pending(self) -> int:
        return len(self._heap) - len(self._cancelled)


def _deepcopy_bound_builtin(x: Any, memo: dict[int, Any]) -> Any:
    owner = getattr(x, "__self__", None)
    if owner is None or isinstance(owner, (types.ModuleType, type)):
        return x                      # a function (len, heappush) or a class's method: shared
    return getattr(copy.deepcopy(owner, memo), x.__name__)


def deepcopy_machine(obj: T, memo: dict[int, Any] | None = None) -> T:
    """copy.deepcopy, with the bound methods of compiled classes bound to the copies.

    A method of a mypyc-compiled object is a builtin method to Python's copy module, which
    copies it as an atom: a copied scheduler's events, a copied UART's device calls or a
    copied register file's hooks would still call the original objects. Here such a method is
    bound to the copy of its object, as copy does for a Python method (pure Python: the same
    result as copy.deepcopy)."""
    dispatch: dict[Any, Any] = getattr(copy, "_deepcopy_dispatch")     # the copy module's type table
    key = types.BuiltinMethodType
    saved = dispatch.get(key)
    dispatch[key] = _deepcopy_bound_builtin
    try:
        return copy.deepcopy(obj, memo)
    finally:
        if saved is None:
            del dispatch[key]
        else:
            dispatch[key] = saved
