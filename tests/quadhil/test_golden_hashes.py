"""Golden replay: `quadhil run` of three shipped scenarios gives exactly the bytes recorded in
golden_hashes.json (capture.qcap, flight.csv, trace.csv). A speed change must leave them alone;
a deliberate model change (gains, device model, plant) updates them, and says so in its commit:

    python -m tests.quadhil.test_golden_hashes --update

The runs are 10 s (take-off and the first hover, stick flying, wind gusts), seed 0."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path

import pytest

GOLDEN = Path(__file__).with_name("golden_hashes.json")
CASES = (("default", 10.0), ("sticks-hover", 10.0), ("gusty", 10.0))
FILES = ("capture.qcap", "flight.csv", "trace.csv")


def run_hashes(scenario: str, duration_s: float) -> dict[str, str]:
    from quadhil.cli import main

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run"
        with contextlib.redirect_stdout(io.StringIO()):
            rc = main(["run", scenario, "--duration", str(duration_s), "--seed", "0", "--out", str(out),
                       "--quiet", "--no-plots"])
        assert rc == 0
        return {f: hashlib.sha256((out / f).read_bytes()).hexdigest() for f in FILES}


@pytest.mark.parametrize("scenario,duration_s", CASES)
def test_run_bytes_equal_the_golden_hashes(scenario, duration_s):
    want = json.loads(GOLDEN.read_text())[scenario]
    got = run_hashes(scenario, duration_s)
    assert got == want, (f"{scenario}: the run's bytes changed. If the model was changed on purpose, "
                         "update: python -m tests.quadhil.test_golden_hashes --update")


if __name__ == "__main__":
    if "--update" not in sys.argv:
        raise SystemExit(__doc__)
    GOLDEN.write_text(json.dumps({sc: run_hashes(sc, d) for sc, d in CASES}, indent=1) + "\n")
    print(f"wrote {GOLDEN}")
