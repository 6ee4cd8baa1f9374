"""Convert run folders of the old (pickle) format to the safe one, and write SHA-256 manifests.

    python -m agents.learning.convert RUN_DIR [RUN_DIR ...] --trust-pickle [--keep-pickle] [--manifest DIR]
    python -m agents.learning.convert --manifest agents/pretrained        # only (re)write DIR/SHA256SUMS

Old format (train.py before the safe-files change): ``vecnormalize.pkl`` / ``best_vecnormalize.pkl``
(pickled VecNormalize), ``replay_buffer.pkl`` (pickled ReplayBuffer), and a ``config.json``
without the policy's spaces, so that the policy could only be loaded through SB3's own loader,
which unpickles the archive's ``data`` entry.  Converting *reads those pickles once* (hence
``--trust-pickle``: convert only folders whose origin you trust) and writes:

* ``vecnormalize.json`` / ``best_vecnormalize.json`` (:func:`agents.runs.files.save_vecnormalize`);
* ``config.json`` with ``"spaces"`` (observation and action space the policy sees) and
  ``"format": 2``, from which :class:`agents.learning.policies.PolicyController` rebuilds the policy and reads
  only the weights of the archive (the ``.zip`` files are not changed);
* ``progress.json`` (steps done, gradient updates, best validation return) and, from
  ``replay_buffer.pkl``, ``replay_buffer.npz``, so that ``train.py --resume`` continues the run.

Then it checks that each converted policy gives *the same outputs* as the old loader on 512
observations drawn around the normalisation statistics (``numpy.array_equal``; the same torch
operations run on the same weights) and removes the pickles (unless ``--keep-pickle``).
``--manifest DIR`` (re)writes ``DIR/SHA256SUMS`` afterwards (``agents/pretrained`` after
converting a retrained shipped agent).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from agents.learning.policies import PolicyController
from agents.learning.recipes import ALGOS
from agents.learning.recipes import algo_class
from agents.runs.errors import AgentError
from agents.runs.files import (
    RunFileError,
    atomic_write_json,
    read_json,
    save_replay_buffer,
    save_vecnormalize,
    spaces_record,
    write_manifest,
)

FORMAT = 2


def _unpickle(path):
    import pickle

    with open(path, "rb") as fh:
        return pickle.load(fh)


def _best_mean_reward(folder: Path) -> float:
    f = folder / "evaluations.npz"
    if not f.is_file():
        return float("-inf")
    with np.load(f, allow_pickle=False) as z:
        res = z["results"]
    return float(np.max(np.mean(res, axis=1))) if len(res) else float("-inf")


def _check_same_outputs(folder: Path, stem: str, cfg_old: dict, cfg_new: dict, rng) -> float:
    """Largest |u_old - u_new| over 512 observations (raises unless they are identical)."""
    zp = folder / f"{stem}.zip"
    prefix = "best_" if stem == "best_model" else ""
    pkl, js = folder / f"{prefix}vecnormalize.pkl", folder / f"{prefix}vecnormalize.json"
    old = PolicyController(zp, pkl if pkl.exists() else None, cfg_old, trust_pickle=True)
    new = PolicyController(zp, js if js.exists() else None, cfg_new)
    n_obs = old.model.observation_space.shape[0] // old.frame_stack
    if old.obs_rms is not None:
        mu, sd = np.asarray(old.obs_rms.mean), np.sqrt(np.asarray(old.obs_rms.var))
    else:
        mu, sd = np.zeros(n_obs), np.ones(n_obs)
    obs = (mu + sd * rng.standard_normal((512, n_obs)) * rng.uniform(0.0, 3.0, (512, 1))).astype(np.float32)
    u_old, u_new = old.agent_output(obs), new.agent_output(obs)
    if not np.array_equal(u_old, u_new):
        raise AgentError(f"{zp}: the converted policy's outputs differ from the old loader's "
                         f"(max |du| = {np.max(np.abs(u_old - u_new)):.3g}); nothing removed")
    return float(np.max(np.abs(u_old - u_new)))


def convert(folder, keep_pickle: bool = False, rng=None) -> list[str]:
    """Convert one run folder in place (see the module docstring); return what was done, one line each."""
    folder = Path(folder)
    rng = np.random.default_rng(0) if rng is None else rng
    cfg = read_json(folder / "config.json", "run configuration")
    algo = cfg.get("algo")
    if algo not in ALGOS:
        raise AgentError(f"{folder / 'config.json'}: unknown algo {algo!r}")
    zips = [s for s in ("model", "best_model") if (folder / f"{s}.zip").is_file()]
    if not zips:
        raise AgentError(f"{folder} holds no model.zip or best_model.zip")
    pickles = [n for n in ("vecnormalize.pkl", "best_vecnormalize.pkl", "replay_buffer.pkl") if (folder / n).is_file()]
    if cfg.get("format") == FORMAT and "spaces" in cfg and not pickles:
        return ["already in the safe format"]
    done = []
    models = {s: algo_class(algo).load(str(folder / f"{s}.zip"), device="cpu") for s in zips}
    spaces = spaces_record(next(iter(models.values())))
    new_cfg = {**cfg, "spaces": spaces, "format": FORMAT}
    for prefix in ("", "best_"):
        pkl = folder / f"{prefix}vecnormalize.pkl"
        if pkl.is_file():
            save_vecnormalize(_unpickle(pkl), folder / f"{prefix}vecnormalize.json")
            done.append(f"{pkl.name} -> {prefix}vecnormalize.json")
    if "model" in models:
        m = models["model"]
        progress = {"num_timesteps": int(m.num_timesteps), "n_updates": int(getattr(m, "_n_updates", 0)),
                    "episode_num": int(getattr(m, "_episode_num", 0)), "best_mean_reward": _best_mean_reward(folder),
                    "target_timesteps": int(cfg.get("total_timesteps", m.num_timesteps)), "complete": True}
        rb = folder / "replay_buffer.pkl"
        if rb.is_file() and hasattr(m, "load_replay_buffer"):
            m.load_replay_buffer(str(rb))
            progress["replay_buffer"] = save_replay_buffer(m.replay_buffer, folder / "replay_buffer.npz")
            done.append("replay_buffer.pkl -> replay_buffer.npz")
        atomic_write_json(folder / "progress.json", progress)
        done.append(f"progress.json ({progress['num_timesteps']} steps)")
    for s in zips:
        _check_same_outputs(folder, s, cfg, new_cfg, rng)
        done.append(f"{s}.zip: same outputs on 512 observations with weights-only loading")
    atomic_write_json(folder / "config.json", new_cfg)
    if not keep_pickle:
        for name in ("vecnormalize.pkl", "best_vecnormalize.pkl", "replay_buffer.pkl"):
            if (folder / name).is_file():
                (folder / name).unlink()
                done.append(f"removed {name}")
    return done


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.learning.convert", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folders", nargs="*", metavar="RUN_DIR", help="run folders to convert in place")
    p.add_argument("--trust-pickle", action="store_true",
                   help="required to convert: the old files are pickles, read once (trust their origin)")
    p.add_argument("--keep-pickle", action="store_true", help="keep the old .pkl files")
    p.add_argument("--manifest", metavar="DIR", default=None, help="(re)write DIR/SHA256SUMS afterwards")
    args = p.parse_args(argv)
    if not args.folders and not args.manifest:
        p.error("give RUN_DIR(s) and/or --manifest DIR")
    try:
        if args.folders and not args.trust_pickle:
            raise AgentError("converting reads the old pickle files once: pass --trust-pickle if you trust "
                             "the folders' origin")
        for f in args.folders:
            for line in convert(f, keep_pickle=args.keep_pickle):
                print(f"{f}: {line}")
        if args.manifest:
            print(f"wrote {write_manifest(args.manifest)}")
    except (AgentError, RunFileError) as e:
        print(f"agents.learning.convert: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
