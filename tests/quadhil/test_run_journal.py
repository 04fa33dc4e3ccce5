"""The run's journal (quadhil/journal.py) writes flight.csv and trace.csv as the flight goes; at
its end the files must hold exactly the bytes of the whole flight written at once."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadbase.tables import write_table
from quadhil.journal import RunJournal
from quadhil.run import flight_columns, make_emulation
from quadhil.scenario import load_scenario


def test_the_journals_files_are_the_whole_flights_bytes(tmp_path):
    sc = load_scenario("default")
    emu = make_emulation(sc, seed=0, record_devices=True)
    j = RunJournal(tmp_path, emu, lambda rows: flight_columns(emu, rows, sc), emu.tb.mclk_hz)
    written = []       # the SONAR column of each step's rows as the step wrote them

    def step(done, total):
        n = sum(len(w) for w in written)
        j.step(done)
        written.append(flight_columns(emu, emu.rows[n:], sc)["height_sonar_m"])

    emu.run(4.0, progress=step)
    j.close()
    cols = flight_columns(emu, emu.rows, sc, 4.0)
    # the SONAR reading lands in the row of its ping, ~70 ms back: a row the journal already
    # wrote changes after its step (finish_flight_csv writes such rows again)
    sonar = np.concatenate(written)
    assert len(written) == 4 and np.any(np.isfinite(cols["height_sonar_m"]) & ~np.isfinite(sonar))
    j.finish_flight_csv(cols, tmp_path / "flight.csv")
    write_table(tmp_path / "whole.csv", cols)
    assert (tmp_path / "flight.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    assert j.trace_final()
    emu.trace.write_csv(tmp_path / "whole-trace.csv")
    assert (tmp_path / "trace.csv").read_bytes() == (tmp_path / "whole-trace.csv").read_bytes()
    assert not list(Path(tmp_path).glob("*.tmp"))


def test_a_trace_event_that_needs_quotes_is_written_as_csv_writes_it():
    import csv
    import io

    from quadhil.journal import trace_text

    recs = [(32, "imu_frame_start", 0, 0), (64, 'odd, "name"', 1, -1)]
    buf = io.StringIO()
    csv.writer(buf).writerows([t, f"{t / 32e6:.9f}", e, c, v] for t, e, c, v in recs)
    assert trace_text(recs, 32_000_000) == buf.getvalue()
    assert trace_text(recs[:1], 32_000_000) == buf.getvalue().split("\r\n")[0] + "\r\n"
