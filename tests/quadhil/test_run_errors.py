"""Bad arguments to `quadhil run` are one line on stderr, exit 2, and leave no run directory."""

from __future__ import annotations

import pytest

from quadhil.cli import main


@pytest.mark.parametrize("args, words", [
    (["--effect", "bogus:x=1"], "unknown effect 'bogus'"),
    (["--effect", "ground_effect:rotor_radius_m=-1"], "rotor_radius_m"),
    (["--params", "no-such-params.toml"], "cannot open"),
    (["--effects-file", "no-such-effects.toml"], "cannot open"),
    (["--duration", "-3"], "--duration"),
    (["--speed", "-1"], "--speed"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, capsys, args, words):
    out = tmp_path / "never"
    assert main(["run", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadhil run: error:") and words in err[0]
    assert not out.exists()


def test_a_non_empty_output_directory_is_refused(tmp_path, capsys):
    (tmp_path / "old.txt").write_text("a previous run")
    assert main(["run", "--out", str(tmp_path)]) == 2
    assert "not an empty directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.txt"]


def test_default_directories_are_numbered_and_never_reused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert main(["run", "hover", "--duration", "0.2", "--seed", "5", "--quiet", "--no-plots"]) == 0
    printed = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("runs")]
    assert printed == ["runs/hover-5-1", "runs/hover-5-2"]
    assert (tmp_path / "runs" / "hover-5-2" / "flight.csv").is_file()


def test_list_names_every_shipped_scenario(capsys):
    from quadhil.scenario import shipped

    assert main(["run", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == shipped()
