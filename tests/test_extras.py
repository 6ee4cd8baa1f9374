"""The base install runs the environment, training and evaluation; tuning needs the ``tune`` extra,
and its command lines say how to get it when Optuna is missing."""

import importlib.util

import pytest

from agents.cli.train import main as train
from agents.cli.tune import main as tune
from agents.runs import errors


@pytest.fixture
def no_optuna(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(errors.importlib.util, "find_spec", lambda name, *a: None if name == "optuna" else real(name, *a))


def test_tune_without_optuna_says_how_to_install_it(no_optuna, tmp_path, capsys):
    rc = tune(["--storage", str(tmp_path / "j.log"), "--study-name", "x", "--n-trials", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "torsioride[tune]" in err[0]
    assert not (tmp_path / "j.log").exists()


def test_train_from_a_study_without_optuna_says_how_to_install_it(no_optuna, tmp_path, capsys):
    rc = train(["--storage", str(tmp_path / "j.log"), "--study-name", "x", "--trial-id", "best"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "torsioride[tune]" in err[0]


def test_with_optuna_the_check_passes():
    pytest.importorskip("optuna")
    assert errors.missing_tune_extra() is None
