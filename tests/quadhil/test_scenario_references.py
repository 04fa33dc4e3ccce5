"""Property: the vectorised references equal the scalar ones, and an unnamed reference carries on."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quadhil.scenario import REF_AXES, parse_scenario

VALUE = {
    "roll_deg": st.floats(-30, 30), "pitch_deg": st.floats(-30, 30),
    "yaw_rate_dps": st.floats(-360, 360), "height_m": st.floats(0, 5),
}


@st.composite
def scenarios(draw):
    """(Scenario, spec): spec[i][axis] is None (not named), a number (held) or a (from, to) ramp."""
    lines = ['initial = "hover"', "initial_height_m = 0.5"]
    spec = []
    for _ in range(draw(st.integers(1, 6))):
        lines.append("[[segment]]")
        lines.append(f"duration_s = {draw(st.floats(0.05, 10.0))!r}")
        seg = {}
        for axis in REF_AXES:
            kind = draw(st.sampled_from(["none", "hold", "ramp"]))
            if kind == "hold":
                seg[axis] = draw(VALUE[axis])
                lines.append(f"{axis} = {seg[axis]!r}")
            elif kind == "ramp":
                seg[axis] = (draw(VALUE[axis]), draw(VALUE[axis]))
                lines.append(f"{axis} = [{seg[axis][0]!r}, {seg[axis][1]!r}]")
            else:
                seg[axis] = None
        spec.append(seg)
    return parse_scenario("\n".join(lines) + "\n", "p.toml"), spec


@settings(max_examples=150, deadline=None)
@given(scenarios(), st.lists(st.floats(0, 70), min_size=1, max_size=20))
def test_vectorised_references_equal_the_scalar_ones(sc_spec, times):
    sc, _ = sc_spec
    vec = sc.references(np.array(times))
    for i, t in enumerate(times):
        for axis, v in zip(REF_AXES, sc.reference_at(t)):
            assert abs(vec[axis][i] - v) <= 1e-9 * max(1.0, abs(v)), (axis, t)


@settings(max_examples=150, deadline=None)
@given(scenarios())
def test_named_references_are_taken_and_unnamed_ones_continue(sc_spec):
    sc, spec = sc_spec
    last = {"roll_deg": 0.0, "pitch_deg": 0.0, "yaw_rate_dps": 0.0, "height_m": 0.5}
    t = 0.0
    for seg, given_ in zip(sc.segments, spec):
        assert seg.t0_s == t
        t = seg.t1_s
        for axis in REF_AXES:
            g = given_[axis]
            want = (last[axis], last[axis]) if g is None else (g, g) if not isinstance(g, tuple) else g
            assert seg.refs[axis] == want, (axis, seg.label)
            last[axis] = want[1]
            mid = sc.reference_at((seg.t0_s + seg.t1_s) / 2)[REF_AXES.index(axis)]
            assert min(want) - 1e-9 <= mid <= max(want) + 1e-9       # a ramp stays between its ends


@settings(max_examples=150, deadline=None)
@given(scenarios(), st.lists(st.floats(-5, 70), min_size=1, max_size=20), st.data())
def test_the_scalar_segment_index_is_the_vectorised_one_at_the_boundaries_too(sc_spec, times, data):
    """segment_index (bisect on the start times, once a cycle) = segment_of (np.searchsorted)."""
    sc, _ = sc_spec
    edges = [s.t0_s for s in sc.segments] + [s.t1_s for s in sc.segments]
    ts = times + edges + [data.draw(st.sampled_from(edges))]
    want = sc.segment_of(np.array(ts))
    assert [sc.segment_index(t) for t in ts] == want.tolist()
