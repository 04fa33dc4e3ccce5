"""Without the campaign extra (pyproject.toml: dask, distributed, pyarrow; a plain `pip install
'.[test]'` leaves them out), `quadhil campaign` and `quadhil run --row` say so in one line,
with the command that installs them, and exit 2; nothing else needs them."""

from __future__ import annotations

import importlib.util

import pytest

import quadhil.campaign as campaign
from quadhil.cli import main


@pytest.fixture
def no_pyarrow(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(campaign.importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))


@pytest.mark.parametrize("argv", [["campaign", "--example", "robustness"],
                                  ["campaign", "diagnose", "x.csv", "--out", "fleet"],
                                  ["run", "--row", "results.parquet:0"]])
def test_a_missing_campaign_extra_is_one_line_naming_the_install_command(argv, no_pyarrow, tmp_path,
                                                                          monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "the campaign extra is not installed (" in err and "pyarrow" in err, err
    assert "pip install dask distributed pyarrow bokeh" in err and "'.[test,campaign]'" in err, err
    assert list(tmp_path.iterdir()) == []          # nothing written


def test_help_needs_no_extra(no_pyarrow, capsys):
    with pytest.raises(SystemExit) as e:
        main(["campaign", "--help"])
    assert e.value.code == 0 and "Dask" in capsys.readouterr().out
