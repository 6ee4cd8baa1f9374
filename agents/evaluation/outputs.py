"""Files for engineers from one evaluation: a per-terrain metrics table (``evaluate.py --csv``)
and the seat time histories of every controller (``evaluate.py --export-signals``).

Both are built from what :func:`agents.evaluation.episodes.run_episodes` returns for each controller (the
per-terrain results the JSON summary is made of), so every controller the evaluation runs
appears, new ones included.  Units: SI; translational accelerations m/s^2, rotational rad/s^2,
damping N m s/rad, time s (from the episode start; sample k is the control instant
``(k + 1) * control_period``, when the metrics are sampled).

CSV columns (one row per controller and terrain): the identifying columns (``controller``,
``axle``, ``load``, ``obs_mode``, ``speed_kmh``, ``episode_s``, ``seed``: the terrain seed, and
any extra ones the caller names, e.g. a sensing track), then the metrics :data:`CSV_METRICS`,
each headed ``name [unit]`` (:mod:`torsioride_env.metrics`: ``A8 [m/s^2]``, ``weighted.z [m/s^2]``,
``unweighted.roll [rad/s^2]`` (band-limited 0.4-100 Hz), ``road_holding.dlc_rms [1]``, ...,
``energy.damper_power_rms_W [W]``), then ``steps``, ``terminated`` and, with a cost,
``episode_cost [1]``.

Signal files, by extension:

* ``.npz`` (numpy): ``controllers``, ``axes``, and per controller NAME ``NAME/t`` (T,),
  ``NAME/seeds`` (E,), ``NAME/seat_acc``, ``NAME/seat_weighted``, ``NAME/seat_band_limited``
  (E, T, 5; the band-limited signal, the environment's ``seat_unweighted``), ``NAME/ct_applied`` (E, T, links) and ``NAME/links`` (link numbers, 1-4: front
  left, front right, rear left, rear right): every evaluation terrain (E of them);
* ``.mat`` (MATLAB, ``scipy.io.savemat``): one struct per controller with the same fields
  (``S = load('sig.mat'); S.passive.seat_weighted``; names made valid MATLAB identifiers,
  the original names in ``controllers``), plus ``axes`` and ``units``;
* ``.csv``: long format, one row per controller, terrain and instant: ``controller``, ``seed``,
  ``t``, ``acc_AXIS``, ``aw_AXIS`` (weighted), ``ab_AXIS`` (band-limited), ``ct_linkI``.

``seat_weighted`` / ``seat_band_limited`` are the environment's own ISO filter outputs: the rms of
an episode's exported signal is the ``weighted.*`` / ``unweighted.*`` of that terrain in the CSV.
"""

from __future__ import annotations

import csv
import io
import json
import re
import sys
from pathlib import Path

import numpy as np

from agents.evaluation.episodes import AXES
from torsioride_env import metrics
from torsioride_env.control.face import env_config
from torsioride_env.files import atomic_write, check_writable, write_all
from torsioride_env.plots import check_format, seat_figures

SIGNAL_FORMATS = (".npz", ".mat", ".csv")
_SIGNALS = ("seat_acc", "seat_weighted", "seat_unweighted", "ct_applied")
#: exported name of an environment signal: the band-limiting filter's output is called what it is
EXPORT_NAMES = {"seat_unweighted": "seat_band_limited"}
_EXPORTED = tuple(EXPORT_NAMES.get(k, k) for k in _SIGNALS)


#: the metric columns of the --csv file, in order (torsioride_env.metrics names; header ``name [unit]``)
CSV_METRICS = ("A8", "a_v", *(f"weighted.{a}" for a in AXES), *(f"unweighted.{a}" for a in AXES),
               "road_holding.dlc_rms", "road_holding.dlc_peak", "road_holding.lift_off_share", "roll.angle_rms_rad",
               "roll.angle_peak_rad", "roll.ltr_rms", "roll.ltr_peak", "travel.rms_rad", "travel.peak_rad",
               "travel.stop_hits", "energy.damper_power_mean_W", "energy.damper_energy_J", "energy.damper_power_rms_W")


def episode_metrics(e: dict) -> dict:
    """One terrain's result of ``run_episodes`` as the nested metric layout of the JSON summary."""
    d = {k: e.get(k) for k in ("A8", "a_v", "weighted", "unweighted", "road_holding", "roll", "energy")}
    d["travel"] = {"rms_rad": e.get("travel_rms"), "peak_rad": e.get("travel_max"), "stop_hits": e.get("stop_hits")}
    return d


def metric_rows(episodes: dict, ident: dict) -> list[dict]:
    """CSV rows: ``episodes`` {controller: per-terrain dicts of ``run_episodes``}, ``ident``
    {controller: identifying columns}; one row per controller and terrain, in run order."""
    rows = []
    for name, eps in episodes.items():
        for e in eps:
            r = {"controller": name, **ident.get(name, {}), "seed": e["seed"]}
            m = episode_metrics(e)
            r.update({metrics.csv_column(k): metrics.lookup(m, k) for k in CSV_METRICS})
            r["steps"], r["terminated"] = e.get("steps"), e.get("terminated")
            if "episode_cost" in e:
                r["episode_cost [1]"] = e["episode_cost"]
            rows.append(r)
    return rows


def write_json(path, doc) -> None:
    """``doc`` as indented JSON, atomically (numpy scalars as floats)."""
    atomic_write(path, json.dumps(doc, indent=2, default=float))


def write_npz(path, **arrays) -> None:
    """Arrays as a compressed ``.npz``, atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(path, buf.getvalue())


def write_csv(path, rows: list[dict]) -> None:
    """Rows (dicts) as CSV, atomically; the columns are the union of the rows' keys in first-seen order."""
    cols = list(dict.fromkeys(k for r in rows for k in r))
    fh = io.StringIO(newline="")
    w = csv.DictWriter(fh, fieldnames=cols)
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, fh.getvalue())


def signal_set(res_signals: dict, seeds: list[int], control_period: float, links) -> dict:
    """One controller's exported arrays from ``run_episodes(...)["signals"]`` ((E, T, k) each);
    ``links``: the env's suspended links (0-3), exported as link numbers 1-4."""
    T = next(iter(res_signals.values())).shape[1]
    out = {"t": control_period * np.arange(1, T + 1), "seeds": np.asarray(seeds, dtype=np.int64),
           "links": np.asarray(links, dtype=np.int64) + 1}
    out.update({EXPORT_NAMES.get(k, k): np.asarray(res_signals[k]) for k in _SIGNALS if k in res_signals})
    return out


def matlab_name(name: str, taken: set) -> str:
    """A valid, unused MATLAB identifier for a controller name (letters first, <= 63 chars)."""
    s = re.sub(r"\W", "_", name)
    if not re.match(r"[A-Za-z]", s):
        s = "c_" + s
    s, base, k = s[:63], s[:60], 1
    while s in taken:
        s, k = f"{base}_{k}", k + 1
    taken.add(s)
    return s


def write_signals(path, sets: dict) -> None:
    """Write ``sets`` {controller: :func:`signal_set`} in the format of ``path``'s extension."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in SIGNAL_FORMATS:
        raise ValueError(f"--export-signals: unknown format {path.suffix!r}; use one of {', '.join(SIGNAL_FORMATS)}")
    names = list(sets)
    buf = io.BytesIO()  # written whole, then atomically
    if ext == ".npz":
        arrays = {f"{n}/{k}": v for n, s in sets.items() for k, v in s.items()}
        np.savez_compressed(buf, controllers=np.array(names), axes=np.array(AXES), **arrays)
    elif ext == ".mat":
        from scipy.io import savemat

        taken: set = {"controllers", "axes", "units"}
        doc = {matlab_name(n, taken): s for n, s in sets.items()}
        units = ("t: s; seat_acc, seat_weighted, seat_band_limited: m/s^2 (x, y, z), rad/s^2 (roll, pitch); "
                 "ct_applied: N m s/rad; arrays (terrain, time, axis)")
        savemat(buf, {**doc, "controllers": np.array(names, dtype=object), "axes": np.array(AXES, dtype=object),
                      "units": units}, do_compression=True)
    else:
        text = io.StringIO(newline="")
        _write_signal_csv(text, sets)
        buf.write(text.getvalue().encode("utf-8"))
    atomic_write(path, buf.getvalue())


def _write_signal_csv(fh, sets: dict) -> None:
    prefix = {"seat_acc": "acc", "seat_weighted": "aw", "seat_band_limited": "ab"}
    w = csv.writer(fh)
    head_done = False
    for name, s in sets.items():
        keys = [k for k in _EXPORTED if k in s]
        if not head_done:
            head = ["controller", "seed", "t"]
            for k in keys:
                head += ([f"{prefix[k]}_{a}" for a in AXES] if k in prefix else [f"ct_link{i}" for i in s["links"]])
            w.writerow(head)
            head_done = True
        for e, seed in enumerate(s["seeds"]):
            block = np.hstack([s[k][e] for k in keys])
            for t, row in zip(s["t"], block):
                w.writerow([name, int(seed), repr(float(t))] + [repr(float(x)) for x in row])


def check_paths(spec) -> str | None:
    """The one-line error of an output path of ``spec`` (an :class:`agents.evaluation.spec.EvaluationSpec`)
    that cannot be written (missing or read-only folder, a folder in its place, unknown format), or
    None; checked before any episode runs."""
    outputs = spec.outputs()
    for opt, path in outputs.items():
        err = check_writable(path, f"--{opt.replace('_', '-')}")
        if err:
            return err
    sig = outputs.get("export_signals")
    if sig is not None and Path(sig).suffix.lower() not in SIGNAL_FORMATS:
        return (f"--export-signals: unknown format {Path(sig).suffix or '(none)'!r} of "
                f"{sig!r}; use {', '.join(SIGNAL_FORMATS)}")
    for opt in ("plot", "pareto"):
        if outputs.get(opt) is not None:
            try:
                check_format(outputs[opt])
            except ValueError as e:
                return f"--{opt}: {e}"
    return None


def run_meta(venv, track: str | None = None) -> dict:
    """What the files need to know of a controller's environment: ``ident`` (the identifying CSV
    columns; ``track``: a sensing-track column ``obs``), ``control_period`` (s) and ``links``
    (suspended links, 0-3)."""

    face = env_config(venv)
    c = face.config
    ident = {"axle": c.axle, "load": c.load, "obs_mode": c.obs_mode}
    if track is not None:
        ident["obs"] = track
    ident.update(speed_kmh=c.speed_kmh, episode_s=c.episode_s)
    return {"ident": ident, "control_period": float(c.control_period), "links": tuple(face.links)}


def write_requested(spec, run: dict, config: dict, prog: str, doc: dict | None = None) -> list[str]:
    """Write the ``--json`` (``doc``), ``--csv``, ``--export-signals`` and ``--plot`` files ``spec``
    asks for, each atomically; a failing one does not stop the others.  Returns the one-line errors.
    ``run``: {"episodes": {controller: run_episodes(...)["episodes"]}, "meta": {controller:
    :func:`run_meta`}, "signals": {controller: run_episodes(..., record_seat=True)["signals"]}}."""
    episodes, meta, seeds = run["episodes"], run["meta"], spec.seeds
    jobs = []

    def wrote(path, fn, note=""):
        def write():
            fn(path)
            print(f"wrote {path}{note}")
        jobs.append((path, write))

    if spec.json is not None and doc is not None:
        wrote(spec.json, lambda p: write_json(p, doc))
    if spec.csv:
        rows = metric_rows(episodes, {n: m["ident"] for n, m in meta.items()})
        wrote(spec.csv, lambda p: write_csv(p, rows),
              f" ({len(rows)} rows: {len(episodes)} controllers x {len(seeds)} terrains)")
    if spec.export_signals or spec.plot:
        signals = {n: signal_set(s, seeds, meta[n]["control_period"], meta[n]["links"])
                   for n, s in (run.get("signals") or {}).items()}
        if not signals:
            print(f"{prog}: warning: the environment reports no seat signals; no --plot / --export-signals file",
                  file=sys.stderr)
        else:
            if spec.export_signals:
                wrote(spec.export_signals, lambda p: write_signals(p, signals))
            if spec.plot:
                title = f"axle={config['axle']}, {config['load']}, {config['speed_kmh']:g} km/h"
                jobs.append((spec.plot, lambda: [print(f"wrote {p}") for p in seat_figures(signals, spec.plot, title)]))
    return write_all(jobs, log=lambda m: print(f"{prog}: error: {m}", file=sys.stderr))
