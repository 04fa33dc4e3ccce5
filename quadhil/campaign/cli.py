"""`quadhil campaign`: many flights, or many logs, in parallel on Dask (docs/campaigns.md).

    quadhil campaign SPEC.toml [--out DIR] [--workers N | --scheduler tcp://HOST:8786] [--quiet]
    quadhil campaign --example robustness [--out DIR] ...
    quadhil campaign diagnose LOG... --out DIR [--workers N | --scheduler ...]

A campaign writes DIR/results.parquet (one row per flight), DIR/summary.csv and DIR/report.md
with its plots; run again with the same spec and DIR, it flies only what is not recorded yet.
`quadhil run --row DIR/results.parquet:INDEX` flies one row again, exactly.
"""

from __future__ import annotations

import argparse
from importlib import resources
from pathlib import Path
from typing import Any

from quadbase.errors import InputError
from quadhil.campaign import require_extra
from quadhil.campaign.engine import ArgParser, add_cluster_args


def examples() -> list[str]:
    return sorted(p.name[:-5] for p in (resources.files("quadhil.campaign") / "examples").iterdir()
                  if p.name.endswith(".toml") and not p.name.endswith("-flight.toml"))


def _parser() -> argparse.ArgumentParser:
    ap = ArgParser(prog="quadhil campaign",
                 description="fly many flights in parallel on Dask: grids and seeded draws over scenarios, "
                             "parameters, effects, tunables and sensors (docs/campaigns.md); "
                             "`quadhil campaign diagnose LOG... --out DIR` diagnoses many logs")
    ap.add_argument("spec", nargs="?", help="the campaign spec (TOML)")
    ap.add_argument("--example", metavar="NAME",
                    help="run a shipped example: robustness (mass and battery margin), integrator (why)")
    ap.add_argument("--out", metavar="DIR", help="campaign directory (default campaigns/<name>); "
                                                 "an unfinished one with the same spec is resumed")
    ap.add_argument("--no-report", action="store_true", help="results.parquet and summary.csv only")
    add_cluster_args(ap)
    return ap


def campaign_main(argv: list[str]) -> int:
    if argv and argv[0] == "diagnose":
        from quadhil.campaign.fleet import fleet_main

        if not {"-h", "--help"} & set(argv):
            require_extra()
        return fleet_main(argv[1:])
    args = _parser().parse_args(argv)
    from quadhil.campaign import spec as specmod

    if args.example:
        if args.spec:
            raise InputError("give a SPEC or --example NAME, not both")
        if args.example not in examples():
            raise InputError(f"--example {args.example!r}: shipped examples are {', '.join(examples())}")
        res = resources.files("quadhil.campaign") / "examples" / f"{args.example}.toml"
        with resources.as_file(res) as p:
            camp = specmod.parse(p.read_text(encoding="utf-8"), f"example {args.example}", p.parent)
    elif args.spec:
        camp = specmod.load(args.spec)
    else:
        raise InputError("give a campaign SPEC.toml, --example NAME or `diagnose LOG...`")
    out = Path(args.out) if args.out else Path("campaigns") / camp.name
    result = run_campaign(camp, out, workers=args.workers, scheduler=args.scheduler, quiet=args.quiet,
                          report=not args.no_report)
    print(out)
    print(f"  {result['flights']} flights ({result['ran']} flown now, {result['failed']} failed rows), "
          f"{result['passed']} within the thesis bounds, {result['crashed']} crashed")
    for line in result.get("findings", []):
        print(f"  {line}")
    return 0


def run_campaign(camp: Any, out: Path, *, workers: int | None = None, scheduler: str | None = None,
                 quiet: bool = False, report: bool = True) -> dict[str, Any]:
    """Expand, check, fly what is not recorded, then write the tables and the report."""
    from quadhil.campaign import draw, engine, rows as rowmod
    from quadhil.campaign.flight import fly_one
    from quadhil.campaign.store import Store

    specs = draw.flights(camp)
    draw.check_all(specs, camp.path)
    require_extra()             # after the spec's checks (they need no Dask), before any file
    digest = draw.digest(specs)
    store = Store(out, "flights", camp.name, digest, len(specs), camp.text)
    done = store.done()
    tasks = [(s["index"], draw.canonical(s)) for s in specs if s["index"] not in done]

    def failed(i: int, msg: str) -> dict[str, Any]:
        return {"index": i, "seed": specs[i]["seed"], "error": f"worker lost: {msg}", "figures": {}, "meta": {}}

    info = engine.execute(tasks, fly_one, store.write, failed, label=f"campaign {camp.name}",
                          key_prefix=f"flight-{digest[:12]}", already=len(done), total=len(specs),
                          workers=workers, scheduler=scheduler, quiet=quiet)
    store.log_session(info, scheduler, len(tasks))
    records = store.records()
    table = rowmod.flight_rows(camp, specs, records)
    rowmod.write_tables(out, camp, table)
    result: dict[str, Any] = {"flights": len(specs), "ran": len(tasks), **rowmod.counts(table.rows), **info}
    if report:
        from quadhil.campaign.report import write_report

        result["findings"] = write_report(out, camp, table, info)
    return result
