"""The measured-data tables (docs/flight-csv.md): one reader, one writer, exact errors.

A table is UTF-8 CSV with a header row; columns are found by name in any order; unknown
columns are kept. Every error names the file, the line (counted as a text editor does: the
header is line 1) and the column.
"""

from __future__ import annotations

import csv
import math
import re
from array import array
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np

from quadbase.errors import InputError

FLIGHT_REQUIRED = (
    "t_s", "roll_deg", "pitch_deg", "yaw_deg", "height_sonar_m", "height_ir_m",
    "code_1", "code_2", "code_3", "code_4", "vdd_v",
)
FLIGHT_MAY_BE_EMPTY = ("height_sonar_m", "height_ir_m")
FLIGHT_OPTIONAL = (
    "ref_roll_deg", "ref_pitch_deg", "ref_yaw_rate_dps", "ref_height_m",
    "x_m", "y_m", "z_m", "roll_true_deg", "pitch_true_deg", "yaw_true_deg",
    "omega_1_rad_s", "omega_2_rad_s", "omega_3_rad_s", "omega_4_rad_s",
)
CODE_COLUMNS = ("code_1", "code_2", "code_3", "code_4", "code")

# A decimal number as a logger or a spreadsheet writes one, and nothing else: Python's float()
# also takes "1_0" (= 10), "infinity", non-ASCII digits and surrounding blanks, which in a data
# file are mistakes, not numbers.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf)", re.IGNORECASE | re.ASCII)


def number(word: str) -> float:
    """The float a decimal literal means (`nan`, `inf` allowed: the caller judges them);
    ValueError for anything else."""
    if not _NUMBER.fullmatch(word):
        raise ValueError(f"not a number: {word!r}")
    return float(word)


class Table(dict):
    """Column name -> float64 array (NaN where a cell was empty), plus where it came from."""

    path: str
    n: int
    lines: np.ndarray


def read_table(
    path: str | Path,
    required: Sequence[str] = (),
    *,
    may_be_empty: Iterable[str] = (),
    one_of: Sequence[Sequence[str]] = (),
    time_column: str | None = "t_s",
    min_rows: int = 1,
) -> Table:
    """Read a numeric CSV table.

    required      columns that must be present (and non-empty unless in may_be_empty)
    one_of        groups of which at least one column must be present, e.g. (("code", "duty"),)
    time_column   if present in the table, it must strictly increase
    Codes (code, code_1..code_4) must lie in 0..255. Unknown columns are read if numeric,
    otherwise kept as text is not needed and they are skipped.
    """
    path = Path(path)
    may_be_empty = set(may_be_empty)
    fast = _read_plain(path, required, may_be_empty, one_of)
    if fast is not None and fast.n >= min_rows:   # too few rows: the cell-by-cell pass says so
        _validate(fast, path, time_column)
        return fast
    try:
        fh = path.open(newline="", encoding="utf-8-sig")   # a BOM (Excel's UTF-8 CSV) is not part of the header
    except OSError as exc:
        raise InputError(f"cannot open: {exc.strerror}", where=str(path)) from None
    with fh:
        try:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise InputError("empty file, expected a CSV header row", where=str(path))
            header = [h.strip() for h in header]
            _check_header(header, required, one_of, path)
            must = set(required) | {g for grp in one_of for g in grp}
            # array('d') holds a cell in 8 bytes; a list of floats in ~32 (1 M rows x 11 columns: 90 MB, not 350)
            data: dict[str, array] = {h: array("d") for h in header}
            skip: set[str] = set()
            lines: list[int] = []
            for line, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                lines.append(line)
                if len(row) != len(header):
                    raise InputError(
                        f"has {len(row)} fields, the header has {len(header)}", where=f"{path} line {line}"
                    )
                for h, cell in zip(header, row):
                    if h in skip:
                        continue
                    cell = cell.strip()
                    if cell == "":
                        if h in must and h not in may_be_empty:
                            raise InputError("empty cell", where=f"{path} line {line} column {h}")
                        data[h].append(math.nan)
                        continue
                    try:
                        v = number(cell)
                    except ValueError:
                        if h in must or h in FLIGHT_OPTIONAL:
                            raise InputError(f"not a number: {cell!r}", where=f"{path} line {line} column {h}") from None
                        skip.add(h)  # an unknown text column: kept out of the numeric table
                        continue
                    if not math.isfinite(v) and h in must:
                        raise InputError(f"not a finite number: {cell!r}", where=f"{path} line {line} column {h}")
                    data[h].append(v)
        except UnicodeDecodeError as exc:
            raise InputError(f"not UTF-8 text (byte offset {exc.start})", where=str(path)) from None
        except csv.Error as exc:
            raise InputError(f"malformed CSV: {exc}", where=str(path)) from None
    table = Table({h: np.asarray(v, dtype=np.float64) for h, v in data.items() if h not in skip})
    table.path = str(path)
    table.lines = np.asarray(lines, dtype=np.int64)  # the file line of each data row
    table.n = len(next(iter(table.values()))) if table else 0
    if table.n < min_rows:
        raise InputError(f"has {table.n} data rows, at least {min_rows} needed", where=str(path))
    _validate(table, path, time_column)
    return table


_NOT_PLAIN = re.compile(r"[^0-9.,+\-eE\r\n]")   # in a plain table only decimal numbers, commas, newlines
_PLAIN_CHUNK_BYTES = 1 << 22   # text converted at once (~60,000 lines of a flight CSV)


def _check_header(header: list[str], required: Sequence[str], one_of: Sequence[Sequence[str]], path: Path) -> None:
    """The header's own errors: a required column missing, no column of a one_of group, a name twice."""
    for name in required:
        if name not in header:
            raise InputError(f"missing required column {name!r}", where=str(path))
    for group in one_of:
        if not any(g in header for g in group):
            raise InputError("missing column: one of " + ", ".join(repr(g) for g in group) + " is required",
                             where=str(path))
    seen: dict[str, int] = {}
    for i, h in enumerate(header):
        if h in seen:
            raise InputError(f"column {h!r} appears twice (header fields {seen[h] + 1} and {i + 1})", where=str(path))
        seen[h] = i


def _read_plain(path: Path, required: Sequence[str], may_be_empty: set[str],
                one_of: Sequence[Sequence[str]]) -> Table | None:
    """The table when the file is plain (every line decimal numbers or empty cells, no quotes,
    no blanks, nothing read_table would question), read ~3x faster than cell by cell and in
    chunks (the text is never held whole); None otherwise, and read_table's cell-by-cell pass
    then finds and names the problem. A header error is raised here as read_table raises it;
    a row of empty cells only (or a blank line) is skipped as read_table skips it."""
    try:
        fh = path.open(newline="", encoding="utf-8-sig")
    except OSError:
        return None
    blocks: list[np.ndarray] = []
    kept: list[np.ndarray] = []    # the file line of each row of each block
    line0 = 2
    with fh:
        try:
            first = fh.readline().rstrip("\r\n")
            header = [h.strip() for h in first.split(",")]
            k = len(header)
            if k < 2 or '"' in first:
                return None
            _check_header(header, required, one_of, path)
            while True:
                chunk = fh.readlines(_PLAIN_CHUNK_BYTES)
                if not chunk:
                    break
                text = "".join(chunk)
                del chunk
                if _NOT_PLAIN.search(text):
                    return None
                lines = text.splitlines()
                rows = np.arange(line0, line0 + len(lines), dtype=np.int64)
                line0 += len(lines)
                short = [i for i, ln in enumerate(lines) if ln.count(",") != k - 1]
                if short:
                    if any(lines[i].strip(",") for i in short):
                        return None     # a row of the wrong width: named cell by cell
                    drop = set(short)   # blank, or commas only: no row
                    lines = [ln for i, ln in enumerate(lines) if i not in drop]
                    rows = np.delete(rows, short)
                cells = ",".join(lines).split(",") if lines else []
                # on these characters float() takes exactly what number() takes ("1.2.3", "e", "-" fail)
                block = np.fromiter(map(float, [c or "nan" for c in cells]), float, len(cells)).reshape(-1, k)
                empty = np.isnan(block).all(axis=1)   # every cell empty ("nan" cannot be written here)
                if empty.any():
                    block, rows = block[~empty], rows[~empty]
                blocks.append(block)
                kept.append(rows)
        except (UnicodeDecodeError, ValueError):
            return None
    if not blocks:
        return None
    n = sum(b.shape[0] for b in blocks)
    must = set(required) | {g for grp in one_of for g in grp}
    table = Table()
    for j, h in enumerate(header):
        col = np.concatenate([b[:, j] for b in blocks])
        if h in must and (np.isinf(col).any() or (h not in may_be_empty and np.isnan(col).any())):
            return None   # 1e999, or an empty cell where one is not allowed: named cell by cell
        table[h] = col
    table.path = str(path)
    table.lines = np.concatenate(kept)
    table.n = n
    return table


def _line_of(table: Table, index: int) -> int:
    return int(table.lines[index])


def _validate(table: Table, path: Path, time_column: str | None) -> None:
    if time_column and time_column in table:
        t = table[time_column]
        bad = np.flatnonzero(~(np.diff(t) > 0))
        if bad.size:
            i = int(bad[0]) + 1
            raise InputError(
                f"time does not increase ({t[i - 1]:g} then {t[i]:g})",
                where=f"{path} line {_line_of(table, i)} column {time_column}",
            )
    for name in CODE_COLUMNS:
        if name in table:
            c = table[name]
            bad = np.flatnonzero(~((c >= 0) & (c <= 255)))
            if bad.size:
                i = int(bad[0])
                raise InputError(
                    f"code {c[i]:g} outside 0..255", where=f"{path} line {_line_of(table, i)} column {name}"
                )


def read_flight_csv(path: str | Path, *, min_rows: int = 1) -> Table:
    """A flight CSV (docs/flight-csv.md): one row per 10 ms control cycle."""
    return read_table(path, FLIGHT_REQUIRED, may_be_empty=FLIGHT_MAY_BE_EMPTY, min_rows=min_rows)


def write_table(path: str | Path, columns: dict[str, Sequence[float]], *, fmt: str = "%.9g") -> None:
    """Write columns (name -> equal-length sequence) as CSV; NaN is written as an empty cell."""
    names = list(columns)
    arrays = [np.asarray(columns[n], dtype=np.float64) for n in names]
    n = len(arrays[0]) if arrays else 0
    for name, a in zip(names, arrays):
        if len(a) != n:
            raise ValueError(f"column {name} has {len(a)} values, expected {n}")
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        fh.writelines(table_lines(arrays, fmt=fmt))


_G_FORMAT = re.compile(r"%\.([1-9][0-9]?)g")


def table_lines(arrays: Sequence[np.ndarray], *, fmt: str = "%.9g") -> Iterator[str]:
    """The CSV lines of equal-length columns, no header (write_table's rows)."""
    # rows of Python floats (tolist): formatting them is ~3x faster than indexing numpy scalars,
    # and "%.9g" of a float64 and of its Python float are the same text
    lists = [a.tolist() for a in arrays]
    g = _G_FORMAT.fullmatch(fmt)
    if g is None or not all(a.dtype.kind in "fiub" for a in arrays):
        return (",".join("" if x != x else fmt % x for x in row) + "\n" for row in zip(*lists))
    # a %.Ng format: one template per row (one % for the whole line, ~1.5x faster); an integer
    # column below 10**N prints its digits as %.Ng of its float does, and "%d" of an int is ~4x
    # faster than "%.Ng" of it; NaN, which %g spells "nan" and no number's text contains, is
    # the empty cell
    bound = 10 ** int(g.group(1))
    row = ",".join(["%d" if a.dtype.kind in "iub" and (a.size == 0 or int(np.abs(a).max()) < bound) else fmt
                    for a in arrays]) + "\n"
    if any(a.dtype.kind == "f" and np.isnan(a).any() for a in arrays):
        return ((row % r).replace("nan", "") for r in zip(*lists))
    return (row % r for r in zip(*lists))
