"""Long runs show progress on stderr; short ones stay quiet."""

from __future__ import annotations

import io

from quadhil.progress import Progress


def test_progress_is_quiet_during_the_first_second():
    buf = io.StringIO()
    p = Progress("run", stream=buf)           # quiet_s = 1 s by default
    for k in range(100):
        p.update(k * 0.6, 60.0)
    p.done()
    assert buf.getvalue() == ""


def test_progress_to_a_file_prints_a_line_per_tenth():
    buf = io.StringIO()
    p = Progress("run", unit="s sim", stream=buf, quiet_s=0.0)
    for k in range(601):
        p.update(k * 0.1, 60.0)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 11                        # 0 %, 10 %, ..., 100 %
    assert lines[-1].startswith("run: 60/60 s sim (100 %")
    assert "\r" not in buf.getvalue()


def test_disabled_progress_prints_nothing():
    buf = io.StringIO()
    p = Progress("run", stream=buf, quiet_s=0.0, enabled=False)
    p.update(30.0, 60.0)
    assert buf.getvalue() == ""
