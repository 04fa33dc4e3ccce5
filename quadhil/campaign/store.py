"""The result store of a campaign directory: nothing lost, nothing twice.

    DIR/campaign.json        what this directory holds: the spec's text, its name, the flights'
                             digest (a restart with another spec is refused, not mixed in)
    DIR/flights/000017.json  flight 17's record, written atomically (a temporary file, fsync,
                             os.replace) the moment its result reaches the client
    DIR/results.parquet      one row per flight, sorted by index, from the records (pyarrow)
    DIR/summary.csv          per figure: count, failures, mean, spread, quantiles
    DIR/sessions.jsonl       one line per session: workers, tasks run, wall and run seconds

A record's file name is its flight index, so a flight is recorded at most once whatever the
retries; a restart lists the records and flies only the rest. The parquet holds only what the
specification determines (no wall times, no host names: those stay in the records' "meta"), so
the same spec gives the same bytes on any number of workers.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from quadbase.errors import InputError

FORMAT = "quadhil-campaign/1"
RECORD_KEYS = ("index", "error", "figures", "meta")   # in every record a task or its failure gives


def atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Store:
    def __init__(self, root: str | Path, kind: str, name: str, digest: str, n: int, text: str):
        """Open (or create) DIR for a campaign of n tasks whose specifications hash to digest."""
        self.root = Path(root)
        self.flights = self.root / "flights"
        head = {"format": FORMAT, "kind": kind, "name": name, "tasks": n, "digest": digest, "spec": text}
        meta = self.root / "campaign.json"
        if self.root.exists() and not self.root.is_dir():
            raise InputError("exists and is not a directory: give a fresh --out", where=str(self.root))
        if meta.exists():
            try:
                old = json.loads(meta.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise InputError(f"unreadable campaign.json ({exc}): not a campaign directory", where=str(self.root))
            if not isinstance(old, dict) or "digest" not in old:
                raise InputError("campaign.json holds no 'digest': not a campaign directory", where=str(self.root))
            if old["digest"] != digest:
                raise InputError("holds another campaign (its spec or inputs differ): give a fresh --out, "
                                 "or the same spec to resume it", where=str(self.root))
        elif self.root.exists() and any(self.root.iterdir()):
            raise InputError("exists, is not empty and holds no campaign: give a fresh --out", where=str(self.root))
        try:
            self.flights.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create: {exc.strerror}", where=str(self.root)) from None
        if not meta.exists():
            atomic_write(meta, (json.dumps(head, indent=1) + "\n").encode("utf-8"))
        for stale in self.flights.glob(".*.tmp"):      # a write cut short by a kill: never renamed
            stale.unlink(missing_ok=True)
        self.n = n

    def path_of(self, index: int) -> Path:
        return self.flights / f"{index:06d}.json"

    def done(self) -> set[int]:
        """Indexes with a complete record (a record is complete once it has its name)."""
        out = set()
        for p in self.flights.glob("[0-9]*.json"):
            try:
                out.add(int(p.stem))
            except ValueError:
                continue
        return {i for i in out if i < self.n}

    def write(self, record: Mapping[str, Any]) -> None:
        data = json.dumps(record, sort_keys=True, allow_nan=False, separators=(",", ":")).encode("utf-8")
        atomic_write(self.path_of(int(record["index"])), data + b"\n")

    def log_session(self, info: Mapping[str, Any], scheduler: str | None, ran: int) -> None:
        """One line per session into DIR/sessions.jsonl: workers, tasks run, wall and run seconds
        (engine.execute's info; for the user and the benchmark, never part of the results)."""
        entry = {"workers": info["workers"], "scheduler": scheduler, "ran": ran, "failed": info["failed"],
                 "wall_s": round(info["wall_s"], 3), "run_s": round(info["run_s"], 3),
                 "worker_cpu_s": round(info["worker_cpu_s"], 3),
                 "worker_run_cpu_s": {w: round(c, 3) for w, c in info["worker_run_cpu_s"].items()},
                 "client_run_cpu_s": round(info["client_run_cpu_s"], 3)}
        with open(self.root / "sessions.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(entry, sort_keys=True) + "\n")

    def records(self) -> list[dict[str, Any]]:
        """Every task's record, in index order; InputError naming the file and the field when one
        is missing, unreadable or lacks a key every record has (RECORD_KEYS)."""
        out = []
        for i in range(self.n):
            p = self.path_of(i)
            try:
                rec = json.loads(p.read_text(encoding="utf-8"))
            except FileNotFoundError:
                raise InputError(f"flight {i} has no record yet", where=str(self.flights)) from None
            except (OSError, ValueError) as exc:
                raise InputError(f"unreadable record ({exc})", where=str(p)) from None
            if not isinstance(rec, dict):
                raise InputError("not a record (a JSON object)", where=str(p))
            for key in RECORD_KEYS:
                if key not in rec:
                    raise InputError(f"record without {key!r}", where=f"{p} field {key}")
            if rec["index"] != i:
                raise InputError(f"index {rec['index']!r} in the record of flight {i}", where=f"{p} field index")
            out.append(rec)
        return out


# ---------------------------------------------------------------------- tables

def write_parquet(path: Path, columns: Sequence[tuple[str, str]], rows: Iterable[Mapping[str, Any]],
                  metadata: Mapping[str, str]) -> None:
    """rows (dicts) as a parquet file with the given (name, type) columns, in row order."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = list(rows)
    types = {"float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_(), "string": pa.string()}
    arrays = []
    fields = []
    for name, kind in columns:
        arrays.append(pa.array([r.get(name) for r in rows], type=types[kind]))
        fields.append(pa.field(name, types[kind]))
    schema = pa.schema(fields, metadata={k.encode(): v.encode() for k, v in metadata.items()})
    table = pa.Table.from_arrays(arrays, schema=schema)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp, compression="zstd")
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_parquet(path: str | Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path).to_pylist()
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read as parquet: {exc}", where=str(path)) from None


def quantile(xs: Sequence[float], q: float) -> float:
    s = sorted(xs)
    if not s:
        return math.nan
    pos = q * (len(s) - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def write_summary_csv(path: Path, rows: Sequence[Mapping[str, Any]], figures: Sequence[tuple[str, str]],
                      limits: Mapping[str, float]) -> list[dict[str, Any]]:
    """Per figure: n, missing, failures (beyond its thesis bound, or true for a bool that flags
    trouble), mean, std, min, p05, p50, p95, max; returns the same as dicts."""
    out = []
    for name, kind in figures:
        if kind == "string":
            continue
        vals = [r.get(name) for r in rows]
        present = [float(v) for v in vals if v is not None]
        entry: dict[str, Any] = {"figure": name, "n": len(present), "missing": len(vals) - len(present)}
        if name in limits:
            entry["limit"] = limits[name]
            entry["beyond_limit"] = sum(1 for v in present if v >= limits[name])
        elif kind == "bool":
            entry["true"] = sum(1 for v in present if v)
        if present:
            m = sum(present) / len(present)
            sd = math.sqrt(sum((v - m) ** 2 for v in present) / len(present))
            entry.update(mean=m, std=sd, min=min(present), p05=quantile(present, 0.05),
                         p50=quantile(present, 0.5), p95=quantile(present, 0.95), max=max(present))
        out.append(entry)
    cols = ["figure", "n", "missing", "limit", "beyond_limit", "true", "mean", "std", "min", "p05", "p50", "p95", "max"]
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for e in out:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in e.items()})
    os.replace(tmp, path)
    return out
