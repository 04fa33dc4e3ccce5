"""The campaign's progress output names the Dask dashboard when one runs: the embedded cluster
serves it with bokeh (in quadhil's campaign extra), and the address printed is a live dashboard."""

from __future__ import annotations

import re
import urllib.request

import pytest

from quadhil.campaign import engine
from quadhil.cli import main
from tests.quadhil import campaign_cases as cc

cc.campaign_extra()

TINY = """\
name = "tiny"
scenario = "hover"
duration_s = 0.5
[grid]
"param_scale.m" = [0.95, 1.05]
"""


def test_the_embedded_cluster_serves_a_dashboard_at_the_address_it_reports():
    pytest.importorskip("bokeh")
    cl = engine.Cluster(workers=1)
    try:
        link = cl.dashboard
        assert link is not None and re.fullmatch(r"http://127\.0\.0\.1:\d+/status", link), link
        with urllib.request.urlopen(link, timeout=30) as r:
            page = r.read().decode("utf-8", "replace")
        assert r.status == 200 and "bokeh" in page.lower()
    finally:
        cl.close()


def test_the_progress_output_prints_the_dashboard_address_before_the_bar(tmp_path, capsys):
    pytest.importorskip("bokeh")
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out"), "--workers", "1", "--no-report"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert re.search(r"on 1 worker\(s\), local cluster; dashboard http://127\.0\.0\.1:\d+/status$", err[0]), err[0]
    # then the bar: flights done, failures, rate and ETA
    assert re.search(r"\[#+\] 2/2 done \(100 %\), 0 failed, [\d.]+/min, ETA 0:00:00", err[-1]), err


def test_without_bokeh_the_progress_output_says_why_there_is_no_dashboard(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(engine, "dashboard_support", lambda: False)
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out"), "--workers", "1", "--no-report"]) == 0
    first = capsys.readouterr().err.splitlines()[0]
    assert first.endswith("local cluster; no dashboard (bokeh is not installed: pip install 'bokeh>=3.1')"), first
