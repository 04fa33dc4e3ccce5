"""`quadhil firmware ...`: the vectors file and one-line errors (exit 2) on bad arguments."""

from __future__ import annotations

import csv

from quadhil.cli import main
from firmware.control.vectors import HEADER


def test_vectors_writes_n_rows_with_the_documented_columns(tmp_path, capsys):
    out = tmp_path / "v.csv"
    assert main(["firmware", "vectors", "--n", "250", "--seed", "3", "--out", str(out)]) == 0
    rows = list(csv.reader(out.open()))
    assert tuple(rows[0]) == HEADER and len(rows) == 251
    assert "wrote 250 vectors" in capsys.readouterr().out


def test_bad_arguments_are_one_line_errors_with_exit_2(tmp_path, capsys):
    assert main(["firmware", "vectors", "--n", "0", "--out", str(tmp_path / "v.csv")]) == 2
    assert main(["firmware", "vectors", "--n", "x", "--out", str(tmp_path / "v.csv")]) == 2
    assert main(["firmware", "nonsense"]) == 2
    assert main(["firmware", "compare", str(tmp_path / "missing.csv"), str(tmp_path / "m2.csv")]) == 2
    assert main(["firmware", "vectors", "--n", "5", "--out", str(tmp_path / "no" / "dir" / "v.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and all(line.startswith("quadhil firmware: error:") for line in err)


def test_params_lists_every_tunable(capsys):
    from firmware.tunables import TUNABLES

    assert main(["firmware", "params"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(TUNABLES) + 1 and lines[1].startswith("1,KP_ROLL,s^-2,16,")
