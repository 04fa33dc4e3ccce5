"""An undecided group's members are scored on one basis (docs/diagnose.md "Undecided groups"): on a
bench table of several causes, each member as the final model with it in the group's place, so
that the effects file's word on which member it carries is what was measured."""

from __future__ import annotations

import numpy as np

from quadhil.diagnose import report, scoring
from quadhil.diagnose import thrust_stand as ts

N = 400
GROUP = np.arange(N) // 10
SIGMA = np.ones(1)


def _models(alt_share: float):
    """Residuals of the bench models over one channel: causes a and b in the data; o does
    nearly what a does (its change collinear with a's), leaving alt_share of a's signal."""
    rng = np.random.default_rng(7)
    noise = rng.normal(0, 1, N)
    sa = 1.5 * np.sin(np.arange(N) / 9.0)
    sb = 1.5 * np.cos(np.arange(N) / 23.0)
    res = {(): sa + sb + noise, ("a",): sb + noise, ("b",): sa + noise, ("a", "b"): noise,
           ("b", "o"): alt_share * sa + noise, ("a", "o"): sb + noise, ("o",): alt_share * sa + sb + noise}

    def evaluate(comps):
        r = res[tuple(sorted(comps))]
        return scoring.Trial(tuple(comps), r[:, None], {c: {"k": 1.0} for c in comps}, {c: {"k": 0.1} for c in comps})

    return evaluate


def _score(tr):
    return scoring.normalised_error(scoring.channel_mse(tr.residual), SIGMA)


def test_every_member_of_a_bench_group_is_scored_as_the_final_model_with_it_in_place():
    evaluate = _models(0.08)
    final = evaluate(("a", "b"))
    e_a, e_f = _score(evaluate(("a",))), _score(final)
    steps = [scoring.Step("a", {"k": 1.0}, {}, 1 - e_a / _score(evaluate(())), 9.0, e_a),
             scoring.Step("b", {"k": 1.0}, {}, 1 - e_f / e_a, 9.0, e_f)]
    ts._groups_in_context(steps, final, ["a", "b", "o"], evaluate, SIGMA, GROUP, lambda cur, c: True)
    a = steps[0]
    [o] = a.undecided
    assert o.cause == "o" and not steps[1].undecided
    e0 = _score(evaluate(("b",)))                     # F - a, the model both extend
    assert a.score == e_f and o.score == _score(evaluate(("b", "o")))
    assert np.isclose(a.gain, 1 - e_f / e0) and np.isclose(o.gain, 1 - o.score / e0)
    assert a.score < o.score                          # here the member kept is the lowest


def _group(scores):
    members = [{"cause": c, "parameters": {"k": 1.0}, "uncertainty": {"k": 0.1}, "gain": 0.5, "t_stat": 9.0,
                "score": s, "not_separated_from": []} for c, s in scores]
    return {"cause": "undecided", "members": members, "names": [m["cause"] for m in members], "parameters": {},
            "uncertainty": {}, "gain": 0.5, "t_stat": 9.0, "not_separated_from": []}


def test_the_effects_file_says_lowest_only_when_the_member_it_carries_is_the_lowest():
    class Ext:
        gain = 0.5

    def text(scores):
        result = {"path": "t.csv", "cause": "undecided", "extended": Ext(), "causes": [_group(scores)],
                  "baseline_error": 3.0, "extended_error": 1.2, "family": "bench", "extended_constants": {}}
        return report.effects_text(result).splitlines()[2]

    assert "carries a so that it can be flown, the lowest held-out error (a 1.2, o 1.25;" in text([("a", 1.2), ("o", 1.25)])
    line = text([("a", 1.2), ("o", 1.19)])
    assert "the member the selection kept, not the lowest held-out error (a 1.2, o 1.19;" in line
