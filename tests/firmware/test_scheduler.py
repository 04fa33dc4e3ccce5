"""The scheduler: integer time, events in time order, ties in posting order, nothing polled."""

import heapq
import operator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware.scheduler import Scheduler, deepcopy_machine
from firmware.trace import Trace


def test_events_run_in_time_order_and_ties_in_posting_order():
    s = Scheduler()
    seen = []
    s.at(30, lambda t, a: seen.append((t, a)), "c")
    s.at(10, lambda t, a: seen.append((t, a)), "a")
    s.at(30, lambda t, a: seen.append((t, a)), "d")
    s.at(20, lambda t, a: seen.append((t, a)), "b")
    s.run_until(100)
    assert seen == [(10, "a"), (20, "b"), (30, "c"), (30, "d")]
    assert s.now == 100


def test_now_is_the_event_time_inside_a_callback_and_an_event_may_post_at_now():
    s = Scheduler()
    seen = []

    def first(t, _):
        assert s.now == t == 5
        s.at(t, lambda tt, _: seen.append(("same", tt)))
        s.after(3, lambda tt, _: seen.append(("later", tt)))

    s.at(5, first)
    s.run_until(7)
    assert seen == [("same", 5)]
    s.run_until(8)
    assert seen == [("same", 5), ("later", 8)]


def test_run_until_stops_at_its_end_inclusive():
    s = Scheduler()
    seen = []
    s.at(10, lambda t, a: seen.append(t))
    s.at(11, lambda t, a: seen.append(t))
    s.run_until(10)
    assert seen == [10] and s.now == 10
    assert s.horizon() == 11


def test_cancelled_events_do_not_run_and_past_events_are_refused():
    s = Scheduler()
    seen = []
    h = s.at(10, lambda t, a: seen.append(t))
    s.at(12, lambda t, a: seen.append(t))
    s.cancel(h)
    assert s.next_time() == 12
    s.run_until(20)
    assert seen == [12]
    with pytest.raises(ValueError):
        s.at(19, lambda t, a: None)


def test_horizon_is_the_run_end_plus_one_when_nothing_is_pending():
    s = Scheduler()
    s.run_until(50)
    assert s.horizon() == 51


def test_a_deep_copy_of_a_machine_calls_its_own_objects():
    """A copied scheduler's events run on the copied objects, also when their classes are
    compiled (a compiled bound method is an atom to copy.deepcopy)."""
    s = Scheduler()
    tr = Trace(1000)
    s.at(5, tr.add, "ev")
    s.at(7, operator.add, 1)                       # a plain builtin function stays itself
    s2, tr2 = deepcopy_machine((s, tr))
    s2.run_until(10)
    assert tr2.records == [(5, "ev", -1, 0)] and tr.records == []
    s.run_until(10)
    assert tr.records == [(5, "ev", -1, 0)] and len(tr2.records) == 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.integers(0, 50), st.none()), max_size=200))
def test_the_typed_heap_keeps_heapqs_layout_push_for_push_and_pop_for_pop(ops):
    """The compiled scheduler's own sift (firmware/scheduler.py heap_push, heap_pop, on Events)
    against heapq on the same events as tuples: the same layout after every step and the same
    event popped (a number pushes an event at that time, None pops one), ties on t broken by seq."""
    from firmware import scheduler as sch

    def keys(heap):
        return [(e.t, e.seq) if isinstance(e, sch.Event) else (e[0], e[1]) for e in heap]

    ours: list = []
    theirs: list = []
    for seq, op in enumerate(ops):
        if op is None:
            if theirs:
                assert keys([sch.heap_pop(ours)]) == keys([heapq.heappop(theirs)])
        else:
            sch.heap_push(ours, sch.Event(op, seq, _nothing, None))
            heapq.heappush(theirs, (op, seq, None, None))
        assert keys(ours) == keys(theirs)


def _nothing(t, arg):
    pass
