"""The result store of a campaign directory (quadhil/campaign/store.py) reads what every record
and every session always has strictly: a broken record is an error naming its file and field,
never a row with silent defaults."""

from __future__ import annotations

import json

import pytest

from quadbase.errors import InputError
from quadhil.campaign.store import Store


def _store(tmp_path, n=2):
    return Store(tmp_path / "c", "flights", "t", "d" * 64, n, "spec")


def _record(i):
    return {"index": i, "error": None, "figures": {"rms_z_cm": 1.0}, "meta": {"worker": "w"}}


def test_records_come_back_in_index_order(tmp_path):
    st = _store(tmp_path)
    for i in (1, 0):
        st.write(_record(i))
    assert [r["index"] for r in st.records()] == [0, 1] and st.done() == {0, 1}


@pytest.mark.parametrize("broken,error", [
    (lambda r: r.pop("figures"), "000001.json field figures: record without 'figures'"),
    (lambda r: r.pop("error"), "000001.json field error: record without 'error'"),
    (lambda r: r.update(index=0), "000001.json field index: index 0 in the record of flight 1"),
])
def test_a_record_without_a_key_every_record_has_is_named_by_file_and_field(tmp_path, broken, error):
    st = _store(tmp_path)
    st.write(_record(0))
    rec = _record(1)
    broken(rec)
    st.path_of(1).write_text(json.dumps(rec) + "\n", encoding="utf-8")
    with pytest.raises(InputError, match=error):
        st.records()


def test_an_unreadable_record_is_named_not_a_traceback(tmp_path):
    st = _store(tmp_path, n=1)
    st.path_of(0).write_text('{"index": 0, "err', encoding="utf-8")
    with pytest.raises(InputError, match=r"000000\.json: unreadable record"):
        st.records()


def test_a_campaign_json_without_its_digest_is_not_taken_for_another_campaign(tmp_path):
    _store(tmp_path)
    meta = tmp_path / "c" / "campaign.json"
    head = json.loads(meta.read_text(encoding="utf-8"))
    del head["digest"]
    meta.write_text(json.dumps(head), encoding="utf-8")
    with pytest.raises(InputError, match="holds no 'digest'"):
        _store(tmp_path)


def test_a_session_is_logged_with_the_engines_cpu_figures_and_one_missing_is_no_zero(tmp_path):
    st = _store(tmp_path)
    info = {"workers": 2, "failed": 0, "wall_s": 3.0, "run_s": 2.5, "worker_cpu_s": 4.0,
            "worker_run_cpu_s": {"tcp://a": 2.0, "tcp://b": 1.9}, "client_run_cpu_s": 0.4}
    st.log_session(info, None, 2)
    [line] = (tmp_path / "c" / "sessions.jsonl").read_text(encoding="utf-8").splitlines()
    got = json.loads(line)
    assert got["worker_run_cpu_s"] == {"tcp://a": 2.0, "tcp://b": 1.9} and got["client_run_cpu_s"] == 0.4
    del info["client_run_cpu_s"]
    with pytest.raises(KeyError, match="client_run_cpu_s"):
        st.log_session(info, None, 2)
