"""The identification command: seeded, resumable, writes loadable parameter files and the report."""

import json
import subprocess
import sys
from pathlib import Path

from torsioride_env.params import load_params

ROOT = Path(__file__).resolve().parents[1]


def _run(args, cwd):
    return subprocess.run([sys.executable, "-m", "torsioride_env.paper.calibrate", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_calibrate_cli_resumable_and_outputs(tmp_path):
    common = ["--popsize", "2", "--segment", "1", "--workers", "1", "--polish-share", "0.0",
              "--state", str(tmp_path / "state.npz"), "--out-dir", str(tmp_path), "--report", str(tmp_path / "rep.json")]
    r = _run(["--budget-s", "600", "--generations", "1", *common], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "generation    1" in r.stdout and (tmp_path / "state.npz").exists()
    r2 = _run(["--budget-s", "600", "--generations", "2", "--resume", *common], tmp_path)
    assert r2.returncode == 0, r2.stderr
    assert "resumed" in r2.stdout and "generation    2" in r2.stdout
    for load in ("unloaded", "loaded"):
        p = load_params(load, path=tmp_path / f"{load}.toml")
        assert p.terrain_contact_length == 0.0
    rep = json.loads((tmp_path / "rep.json").read_text())
    assert rep["search"]["generations"] >= 2 and {"checks", "free", "modes", "exceptions"} <= set(rep)
    md = (tmp_path / "parameters.md").read_text()
    assert "| `KTz_f` |" in md and "Calibration targets" in md
    bad = _run(["--workers", "0"], tmp_path)
    assert bad.returncode == 2 and "--workers" in bad.stderr


def test_objective_edge_terms_and_lexicographic_weights():
    from torsioride_env.paper import objective

    u = [0.005, 0.5, 0.995, 0.02, 0.2]  # two on a bound (< 1 %), three more inside the 3 % barrier
    nb, edge = objective.edge_terms(u)
    assert nb == 2
    assert edge == __import__("pytest").approx((0.025 + 0.025 + 0.01) / 0.03)
    # a broken calibration target outweighs one parameter too many on a bound, which outweighs the
    # barrier of every parameter sitting right on its bound
    n = len(objective.vehicle.NAMES)
    assert objective.W_BROKEN > objective.W_AT_BOUND > 0
    assert objective.W_AT_BOUND > objective.W_EDGE * n / 2
