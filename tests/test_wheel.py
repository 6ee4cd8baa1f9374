"""The wheel is the product: it holds the agents, the licence and the console
scripts, and, installed into a fresh virtual environment, runs from another folder.

The wheel is built from a copy of the working tree (``pip wheel --no-build-isolation``: no
download), so the source tree is left untouched.  The venv uses ``--system-site-packages`` for
torch & co. only: the test checks that ``agents`` and ``torsioride_env`` come from the wheel.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__", "runs",
                                                             ".pytest_cache", "*.so"))
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                        str(base / "dist"), str(src)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    (whl,) = (base / "dist").glob("torsioride-*.whl")
    return whl


def test_wheel_contents(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    pre = ROOT / "agents" / "pretrained"
    shipped = {p.relative_to(ROOT).as_posix() for p in pre.rglob("*") if p.is_file()}
    assert len(shipped) >= 17 and shipped <= names, sorted(shipped - names)
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert {"torsioride_env/data/unloaded.toml", "agents/hyperparams/sac.yml", "agents/hyperparams/ppo_twin.yml",
            "agents/hyperparams/oracle/sac_clipped_start.yml"} <= names  # every recipe, the oracle ones too
    ep = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(ep).decode()
    assert "torsioride-train = agents.cli.train:main" in text
    assert "torsioride-evaluate = agents.cli.evaluate:main" in text
    assert "torsioride_env/py.typed" in names  # the package ships its type information


def test_wheel_base_requirements_are_what_the_env_train_and_evaluate_need(wheel):
    """Optuna and its PostgreSQL driver come with the ``tune`` extra, rliable and its pins with ``dev``."""
    zf = zipfile.ZipFile(wheel)
    meta = zf.read(next(n for n in zf.namelist() if n.endswith(".dist-info/METADATA"))).decode()
    reqs = [line.split(":", 1)[1].strip() for line in meta.splitlines() if line.startswith("Requires-Dist:")]
    base = [r for r in reqs if "extra ==" not in r]
    names = {r.split(";")[0].split("[")[0].split("<")[0].split(">")[0].split("=")[0].split("!")[0].strip().lower()
             for r in base}
    assert {"numpy", "scipy", "gymnasium", "stable-baselines3", "torch", "filelock"} <= names
    assert not names & {"optuna", "rliable", "arch", "pandas", "psycopg", "rl-zoo3"}, sorted(names)
    assert any("optuna" in r and 'extra == "tune"' in r for r in reqs)
    assert "Classifier: Typing :: Typed" in meta


@pytest.mark.slow
def test_wheel_in_fresh_venv_runs_from_another_folder(wheel, tmp_path):
    venv = tmp_path / "venv"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=600, env=env)
    py, bindir = venv / "bin" / "python", venv / "bin"
    # --force-reinstall: a torsioride of the same version in the system site-packages (e.g. an editable
    # install of a checkout) must not make pip skip the wheel
    p = subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "--no-index", "--force-reinstall", str(wheel)],
                       capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stdout + p.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run([str(py), "-c", "import agents, torsioride_env; print(agents.__file__); "
                            "print(torsioride_env.__file__)"], cwd=elsewhere, env=env, capture_output=True,
                           text=True, check=True)
    assert all(line.startswith(str(venv)) for line in where.stdout.split()), where.stdout
    p = subprocess.run([str(bindir / "torsioride-evaluate"), "--axle", "both", "--policy", "pretrained", "--all",
                        "--json", "r.json"], cwd=elsewhere, env=env, capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    print(p.stdout)
    res = json.loads((elsewhere / "r.json").read_text())["controllers"]
    agent = "pretrained:both_unloaded"  # the headline agent (sensors track), named by what it is
    assert {"passive", "best_constant", "lqg", agent} <= set(res)
    assert res[agent]["A8"] < res["passive"]["A8"]
    h = subprocess.run([str(bindir / "torsioride-train"), "--help"], cwd=elsewhere, env=env, capture_output=True,
                       text=True, timeout=300)
    assert h.returncode == 0 and "--resume" in h.stdout and "--save-replay-buffer" in h.stdout
