"""lp reproduce on lp.jobs: the same tables in-process and on a local cluster of 2 workers."""
from __future__ import annotations

import pickle

import pytest

from lp.experiments import breuers, zhou

pytest.importorskip("distributed")


def test_zhou_tables_same_for_1_and_2_workers():
    one = zhou.run_experiment((4, 8), progress=False, workers=1)
    two = zhou.run_experiment((4, 8), progress=False, workers=2)
    assert [r.to_dict() for tr in one for r in tr.rows] == [r.to_dict() for tr in two for r in tr.rows]


def test_breuers_trials_same_for_1_and_2_workers():
    one = breuers.run_experiment(trials=2, variances=(1.0,), progress=False, workers=1)
    two = breuers.run_experiment(trials=2, variances=(1.0,), progress=False, workers=2)
    assert pickle.dumps(one) == pickle.dumps(two)
    assert [r.trials for r in one] == [2, 2, 2] and all(r.converged == 2 for r in one)
