"""A plain table (decimal numbers and empty cells only) is read in bulk: the same table, to the
bit, as the cell-by-cell reader makes; anything else goes cell by cell and keeps its exact error."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadbase import tables
from quadbase.errors import InputError
from quadbase.tables import read_table

TEXT = ("t_s,code_1,height_sonar_m,x\n"
        "0,1,,0.1\n0.01,255,1.25e-3,-.5\n0.02,3,,+7.\n0.03,4,0.3,1e999\n")


def _cell_by_cell(monkeypatch, p, *args, **kw):
    with monkeypatch.context() as m:
        m.setattr(tables, "_read_plain", lambda *a: None)
        return read_table(p, *args, **kw)


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_a_plain_table_is_the_table_the_cell_by_cell_reader_makes(tmp_path, monkeypatch, newline):
    p = tmp_path / "t.csv"
    p.write_bytes(TEXT.replace("\n", newline).encode())
    assert tables._read_plain(p, ["t_s"], {"height_sonar_m"}, ()) is not None   # the bulk path was taken
    a = read_table(p, ["t_s", "code_1", "height_sonar_m"], may_be_empty=["height_sonar_m"])
    b = _cell_by_cell(monkeypatch, p, ["t_s", "code_1", "height_sonar_m"], may_be_empty=["height_sonar_m"])
    assert set(a) == set(b) and a.n == b.n == 4 and list(a.lines) == list(b.lines) == [2, 3, 4, 5]
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k
    assert a["x"][3] == np.inf and np.isnan(a["height_sonar_m"][0])


@pytest.mark.parametrize("text,error", [
    ("t_s,v\n0,1_0\n", "line 2 column v: not a number: '1_0'"),
    ("t_s,v\n0,nan\n", "line 2 column v: not a finite number: 'nan'"),
    ("t_s,v\n0,1e999\n", "line 2 column v: not a finite number"),
    ("t_s,v\n0,\n", "line 2 column v: empty cell"),
    ("t_s,v\n0,1,2\n", "line 2: has 3 fields, the header has 2"),
    ("t_s,v\n0,1.2.3\n", "line 2 column v: not a number: '1.2.3'"),
    ("t_s,v\n0,1\n0,2\n", "line 3 column t_s: time does not increase"),
])
def test_anything_not_plain_keeps_the_exact_cell_by_cell_error(tmp_path, text, error):
    p = tmp_path / "t.csv"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=error.replace("(", r"\(").replace(".", r"\.")):
        read_table(p, ["t_s", "v"])


def test_blank_lines_blanks_and_quotes_are_read_cell_by_cell(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text('t_s, v\n0, 1\n\n0.01,"2"\n', encoding="utf-8")
    t = read_table(p, ["t_s", "v"])
    assert list(t["v"]) == [1.0, 2.0] and list(t.lines) == [2, 4]


def _outcome(read):
    try:
        t = read()
    except InputError as exc:
        return ("error", str(exc))
    return ("table", sorted(t), t.n, list(t.lines), {k: t[k].tobytes() for k in t})


_CELL = st.one_of(st.just(""), st.integers(-3, 300).map(str), st.floats(-1e3, 1e3, allow_nan=False).map(repr))
_ROW = st.one_of(
    st.lists(_CELL, min_size=4, max_size=4).map(",".join),       # a row (empty cells among the numbers)
    st.just(",,,"), st.just(""), st.just(","),                   # no data: every cell empty, a blank line
    st.lists(_CELL, min_size=2, max_size=5).map(",".join),       # maybe the wrong width
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(header=st.sampled_from(["t_s,code,v,x", "t_s,code,v,v", "code,v,x,y", "t_s,v,x,y"]),
       rows=st.lists(_ROW, max_size=8), increasing=st.booleans(), newline=st.sampled_from(["\n", "\r\n"]),
       min_rows=st.integers(1, 3))
def test_both_readers_give_the_same_table_or_the_same_error(tmp_path, monkeypatch, header, rows, increasing,
                                                             newline, min_rows):
    """A plain file with empty rows, blank lines, rows of the wrong width, a missing or doubled
    column: the bulk reader and the cell-by-cell reader agree to the bit, or raise the same
    one-line error."""
    if increasing and header.startswith("t_s"):   # most drawn times then increase: the errors after that are reached
        rows = [f"{0.01 * i:.2f}" + r[r.index(","):] if r.count(",") == 3 and r.split(",")[0] else r
                for i, r in enumerate(rows)]
    p = tmp_path / "t.csv"
    p.write_bytes((newline.join([header] + rows) + newline).encode())
    kw = dict(may_be_empty=["x"], one_of=[("code", "duty")], min_rows=min_rows)
    a = _outcome(lambda: read_table(p, ["v"], **kw))
    b = _outcome(lambda: _cell_by_cell(monkeypatch, p, ["v"], **kw))
    assert a == b


def test_rows_of_empty_cells_are_skipped_by_the_bulk_reader_too(tmp_path, monkeypatch):
    p = tmp_path / "t.csv"
    p.write_text("t_s,code,x\n0,1,\n,,\n\n,\n0.01,2,3\n", encoding="utf-8")
    fast = tables._read_plain(p, ["t_s"], {"x"}, ())
    assert fast is not None and fast.n == 2 and list(fast.lines) == [2, 6]   # the bulk path, not a fallback
    assert _outcome(lambda: read_table(p, ["t_s"], may_be_empty=["x"])) == \
        _outcome(lambda: _cell_by_cell(monkeypatch, p, ["t_s"], may_be_empty=["x"]))


@pytest.mark.parametrize("header,error", [
    ("t_s,x\n", "missing required column 'code'"),
    ("t_s,code,code\n", "column 'code' appears twice (header fields 2 and 3)"),
])
def test_a_bad_header_is_named_by_the_bulk_reader_as_cell_by_cell(tmp_path, header, error):
    p = tmp_path / "t.csv"
    p.write_text(header + "0,1,2\n", encoding="utf-8")
    with pytest.raises(InputError, match=re.escape(error)):
        tables._read_plain(p, ["t_s", "code"], set(), ())


def _cell_by_cell_lines(arrays, fmt):
    return [",".join("" if x != x else fmt % x for x in row) + "\n" for row in zip(*[a.tolist() for a in arrays])]


@pytest.mark.parametrize("fmt", ["%.9g", "%.10g", "%.2g", "%.3f"])
def test_table_lines_write_each_cell_as_the_format_of_its_value_does(fmt):
    # the lines are made a row template at a time, integer columns by %d: the same text as each
    # cell formatted alone, NaN as the empty cell, -0.0, infinities and integers past 10**N kept
    arrays = [np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 1e9, 999999999.0, 1e-320, -1.5e300, 0.1]),
              np.array([0, -1, 99, 999999999, 1000000000, -1000000000, 5, 2**62, -7, 3], dtype=np.int64),
              np.array([True, False] * 5), np.arange(10, dtype=np.uint8)]
    assert list(tables.table_lines(arrays, fmt=fmt)) == _cell_by_cell_lines(arrays, fmt)
    small = [a[2:9:3] for a in arrays[1:]]            # integer columns all below 10**N, no NaN
    assert list(tables.table_lines(small, fmt=fmt)) == _cell_by_cell_lines(small, fmt)
    assert list(tables.table_lines([a[:0] for a in arrays], fmt=fmt)) == []


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**10, 10**10)),
                min_size=1, max_size=20))
def test_table_lines_of_any_values_are_the_cell_by_cell_text(rows):
    arrays = [np.array([f for f, _ in rows], dtype=np.float64), np.array([i for _, i in rows], dtype=np.int64)]
    assert list(tables.table_lines(arrays)) == _cell_by_cell_lines(arrays, "%.9g")
