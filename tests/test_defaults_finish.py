"""tune.py's defaults finish; numeric options are finite; calibrate leaves the shipped vehicle alone.

* a search space is parsed against its recipe before the first trial (every bound and choice);
* a worker stops after ``--max-failures`` failed trials in a row, with the last error;
* RUNNING trials left on a journal are reported at start, ``--fail-stale`` fails and requeues them;
* database connections time out (a server that accepts but never answers);
* every numeric option refuses NaN and infinities; ``calibrate`` writes the package's parameter
  files only with ``--install``.
"""

from __future__ import annotations

import hashlib
import socket
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HP = ROOT / "agents" / "hyperparams"


def lines_of(err: str) -> list[str]:
    return [ln for ln in err.strip().splitlines() if ln.strip() and not ln.startswith("[")]  # (Optuna's log lines)


def tune(args, capsys):
    from agents.cli.tune import main

    rc = main([str(a) for a in args], prog="tune.py")
    cap = capsys.readouterr()
    return rc, cap.out, lines_of(cap.err)


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_shipped_search_spaces_fit_their_recipes(algo):
    """Every bound and choice of each shipped search space makes a valid entry of its default recipe."""
    from agents.learning.recipes import load_hyperparams
    from agents.learning.search_space import check_against, load_search_space

    space = load_search_space(HP / "search" / f"{algo}.yml", algo)
    check_against(space, load_hyperparams(algo), algo)


def test_obsolete_key_refused_before_any_trial(tmp_path, capsys):
    """A space sampling the old key actor_lr_scale against the shipped SAC recipe: one line, no trial."""
    optuna = pytest.importorskip("optuna")
    search = tmp_path / "s.yml"
    search.write_text("actor_lr_scale: {type: float, low: 0.1, high: 1.0, log: true}\n")
    journal = tmp_path / "j.log"
    rc, _, lines = tune(["--storage", journal, "--study-name", "d", "--search", search, "--n-trials", 2,
                         "--timesteps", 64, "--runs-dir", tmp_path / "runs"], capsys)
    assert rc == 2 and len(lines) == 1 and "actor_lr_scale" in lines[0] and "does not fit the recipe" in lines[0], lines
    assert not (tmp_path / "runs").exists()
    if journal.exists():
        from optuna.storages import JournalStorage
        from optuna.storages.journal import JournalFileBackend

        storage = JournalStorage(JournalFileBackend(str(journal)))
        assert all(not optuna.load_study(study_name=s.study_name, storage=storage).trials
                   for s in optuna.get_all_study_summaries(storage))


def test_worker_stops_after_consecutive_failures():
    """Trials that always fail: the worker stops after max_failures of them, naming the last error."""
    optuna = pytest.importorskip("optuna")
    from agents.learning import tuning as T

    optuna.logging.set_verbosity(optuna.logging.ERROR)

    class Failing:
        interrupted = os_error = error = None
        calls = 0

        def __call__(self, trial):
            self.calls += 1
            self.error = f"ValueError: bad value {self.calls}"
            raise ValueError(self.error)

    study, obj, log = optuna.create_study(), Failing(), []
    rc = T.work(study, obj, n_trials=2, log=log.append, max_failures=4)
    assert rc == 1 and obj.calls == 4 and len(study.trials) == 4
    assert "4 trials in a row failed" in log[-1] and "bad value 4" in log[-1]


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_tune_defaults_finish(algo, tmp_path, capsys):
    """tune.py with the shipped recipe and search space of each algorithm and a tiny budget exits 0
    with complete trials."""
    optuna = pytest.importorskip("optuna")
    journal = tmp_path / "j.log"
    rc, out, lines = tune(["--algo", algo, "--storage", journal, "--study-name", "d", "--n-trials", 1,
                           "--timesteps", 64, "--eval-episodes", 1, "--episode-s", 1, "--n-envs", 2,
                           "--runs-dir", tmp_path / "runs"], capsys)
    assert rc == 0, lines
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(study_name="d", storage=JournalStorage(JournalFileBackend(str(journal))))
    assert [t.state.name for t in study.trials] == ["COMPLETE"]


def test_stale_running_trials_reported_and_failed(tmp_path):
    """A trial left RUNNING on a journal (its worker killed) is reported; --fail-stale fails it and
    queues its parameters again."""
    optuna = pytest.importorskip("optuna")
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from agents.learning import tuning as T

    study = optuna.create_study(storage=JournalStorage(JournalFileBackend(str(tmp_path / "j.log"))), study_name="s")
    t = study.ask()
    t.suggest_float("x", 0, 1)
    log = []
    assert T.fail_stale(study, None, log=log.append) == 0 and "--fail-stale" in log[-1]
    assert T.fail_stale(study, 3600, log=log.append) == 0  # younger than an hour: left alone
    assert T.fail_stale(study, 0, log=log.append) == 1
    trials = study.get_trials()
    assert [tr.state.name for tr in trials] == ["FAIL", "WAITING"]
    assert trials[1].params == trials[0].params and trials[1].system_attrs["failed_trial"] == 0  # queued again


def test_database_connection_times_out(monkeypatch):
    """A PostgreSQL server that accepts connections but never answers: open_storage gives up after
    the connect timeout with one line (the password masked)."""
    pytest.importorskip("optuna")
    pytest.importorskip("psycopg")
    from agents.learning import tuning as T

    assert T.connect_timeout_kwargs("postgresql+psycopg://u@h/db") == {"connect_args": {"connect_timeout": 10}}
    monkeypatch.setattr(T, "CONNECT_TIMEOUT_S", 2)
    monkeypatch.setattr(T, "connect_timeout_kwargs", lambda url, seconds=2: {"connect_args": {"connect_timeout": 2}})
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []
    threading.Thread(target=lambda: held.extend(srv.accept() for _ in range(8)), daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(T.TuneError) as e:
        T.open_storage(f"postgresql://u:secret@127.0.0.1:{srv.getsockname()[1]}/db")
    assert time.monotonic() - t0 < 60 and "secret" not in str(e.value) and "\n" not in str(e.value)
    srv.close()


# ------------------------------------------------------------------------- numbers, calibrate
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_numeric_options_refuse_non_finite(value, tmp_path, capsys):
    """NaN and infinities are refused by every command line's numeric options, in one line."""
    from agents.cli.evaluate import main as evaluate
    from agents.cli.train import main as train
    from torsioride_env.paper.calibrate import parse_args

    for main, opt, rest in ((train, "--speed-kmh", ["--out", tmp_path / "o"]),
                            (train, "--timesteps", ["--out", tmp_path / "o"]),
                            (evaluate, "--speed-kmh", []), (evaluate, "--cost-limit", ["--cost", "tire_load"]),
                            (evaluate, "--episode-s", [])):
        assert main([f"{opt}={value}", *map(str, rest)]) == 2
        err = lines_of(capsys.readouterr().err)
        assert len(err) == 1 and opt in err[0], err
    rc, _, err = tune(["--storage", tmp_path / "j.log", f"--pruner-warmup={value}"], capsys)
    assert rc == 2 and "--pruner-warmup" in err[0]
    for opt in ("--budget-s", "--polish-share", "--warm-spread"):
        with pytest.raises(SystemExit) as e:
            parse_args([f"{opt}={value}", "--out-dir", str(tmp_path / "cal")])
        assert e.value.code == 2
        assert opt in capsys.readouterr().err


def _shipped_digest() -> str:
    from torsioride_env.params import _data_dir

    return "".join(hashlib.sha256((_data_dir() / f).read_bytes()).hexdigest() for f in ("unloaded.toml", "loaded.toml"))


def test_calibrate_writes_the_shipped_parameters_only_with_install(tmp_path, monkeypatch, capsys):
    """calibrate's default output is not the package's data folder; naming that folder needs --install;
    --budget-s nan is refused before anything is written."""
    from torsioride_env.paper import calibrate
    from torsioride_env.params import _data_dir

    monkeypatch.chdir(tmp_path)
    before = _shipped_digest()
    a = calibrate.parse_args([])
    assert a.out_dir.resolve() != _data_dir().resolve() and a.out_dir.resolve().is_relative_to(tmp_path.resolve())
    assert a.report.resolve().is_relative_to(tmp_path.resolve())
    with pytest.raises(SystemExit):
        calibrate.parse_args(["--out-dir", str(_data_dir())])
    assert "--install" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        calibrate.main(["--budget-s", "nan"])
    assert _shipped_digest() == before and not list(tmp_path.rglob("*.toml"))
