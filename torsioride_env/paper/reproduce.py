"""Reproduce the paper's Tables 1 and 2 and Fig. 2 (``python evaluate.py --paper``).

Frequency-domain analysis (:mod:`torsioride_env.spectral`) of the passive model at 5 km/h on
the identified forestry terrain, all four suspension set-ups and both loads.  Numbers in SI:
translational rms in m/s^2, rotational in rad/s^2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from torsioride_env import plots
from torsioride_env.files import atomic_write, check_writable, write_all
from torsioride_env.plots import check_format

from .. import spectral
from ..model import SEAT_OUTPUTS, SUSPENSIONS, assemble
from ..params import LOADS, load_params
from ..terrain import kmh_to_ms
from .tables import PAPER_TABLE1, PAPER_TABLE2, table_dict

SPEED_KMH = 5.0


def compute(speed_kmh: float = SPEED_KMH) -> dict:
    """The JSON document of ``evaluate.py --paper --json``."""
    v = kmh_to_ms(speed_kmh)
    t2: dict = {}
    modes: dict = {}
    for load in LOADS:
        p = load_params(load)
        t2[load], modes[load] = {}, {}
        for s in SUSPENSIONS:
            m = assemble(p, s)
            t2[load][s] = spectral.ride_metrics(m, v).as_dict()
            modes[load][s] = [{"f_hz": md.f_hz, "zeta": md.zeta, "dominant": md.dominant, "energy": md.energy}
                              for md in spectral.modes(m, 12.0)]
    return {"table2": t2, "table1": dict(t2["loaded"]["rear"]), "modes": modes,
            "config": {"speed_kmh": speed_kmh, "exposure_hours": spectral.EXPOSURE_HOURS,
                       "weighting": spectral.WEIGHTING_OF, "unweighted": "ISO 2631-1 band limiting 0.4-100 Hz"}}


def _dev(model: float, paper: float) -> str:
    return f"{100.0 * (model / paper - 1.0):+6.1f}%"


def format_tables(doc: dict) -> str:
    lines = []
    t1 = table_dict(PAPER_TABLE1["model"])
    meas = table_dict(PAPER_TABLE1["measured"])
    m1 = doc["table1"]
    lines.append("Table 1: rear-suspended loaded vehicle, 5 km/h (rms; m/s^2, rad/s^2)")
    lines.append(f"{'':12s}{'':10s}" + "".join(f"{a:>9s}" for a in SEAT_OUTPUTS) + f"{'a_v':>9s}{'A(8)':>9s}")
    for kind in ("unweighted", "weighted"):
        for label, src in (("measured", meas), ("paper", t1), ("this model", m1)):
            row = "".join(f"{src[kind][a]:9.2f}" for a in SEAT_OUTPUTS)
            if kind == "weighted":
                row += f"{src['a_v']:9.2f}{src['A8']:9.2f}"
            lines.append(f"{kind[:12]:12s}{label:10s}{row}")
        row = "".join(f"{_dev(m1[kind][a], t1[kind][a]):>9s}" for a in SEAT_OUTPUTS)
        if kind == "weighted":
            row += f"{_dev(m1['a_v'], t1['a_v']):>9s}{_dev(m1['A8'], t1['A8']):>9s}"
        lines.append(f"{'':12s}{'dev.':10s}{row}")
    lines.append("")
    lines.append("Table 2: paper / this model / deviation, 5 km/h")
    for load in LOADS:
        lines.append(f"-- {load} vehicle")
        hdr = f"{'':16s}" + "".join(f"{s:>24s}" for s in ("front", "rear", "both"))
        lines.append(hdr)
        for kind in ("unweighted", "weighted"):
            for a in SEAT_OUTPUTS:
                cells = []
                for s in ("front", "rear", "both"):
                    pv = table_dict(PAPER_TABLE2[load][s])[kind][a]
                    mv = doc["table2"][load][s][kind][a]
                    cells.append(f"{pv:6.2f} {mv:6.2f} {_dev(mv, pv)}")
                lines.append(f"{kind[:10]:10s} {a:5s}" + "".join(f"{c:>24s}" for c in cells))
        for key in ("a_v", "A8"):
            cells = []
            for s in ("front", "rear", "both"):
                pv = PAPER_TABLE2[load][s][key]
                mv = doc["table2"][load][s][key]
                cells.append(f"{pv:6.2f} {mv:6.2f} {_dev(mv, pv)}")
            lines.append(f"{key:16s}" + "".join(f"{c:>24s}" for c in cells))
        none = doc["table2"][load]["none"]
        lines.append(f"{'(unsuspended)':16s} A(8) {none['A8']:.2f}, a_v {none['a_v']:.2f}")
    lines.append("")
    lines.append("Modes below 5 Hz (f Hz, damping ratio, dominant coordinate):")
    for load in LOADS:
        for s in SUSPENSIONS:
            ms = [m for m in doc["modes"][load][s] if m["f_hz"] < 5.0]
            lines.append(f"  {load:8s} {s:5s} " + ", ".join(f"{m['f_hz']:.2f} ({m['zeta']:.2f}, {m['dominant']})" for m in ms))
    return "\n".join(lines)


def plot_fig2(path: str | Path, speed_kmh: float = SPEED_KMH) -> None:
    """Fig. 2: seat acceleration PSDs (x, y, z, roll) of the unloaded vehicle, front-, rear- and
    both-suspended (exact frequency-domain PSDs); print figure, type by extension (:mod:`..plots`)."""

    p = load_params("unloaded")
    f = np.linspace(0.1, 10.0, 1000)
    psd = {f"{s}-suspended": spectral.seat_psd(assemble(p, s), kmh_to_ms(speed_kmh), f)[1] for s in ("front", "rear", "both")}
    fig = plots.fig2_figure(f, psd, f"Seat acceleration PSD, unloaded vehicle, {speed_kmh:g} km/h (identified parameters)")
    plots.save(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="evaluate.py --paper", description="Reproduce the paper's Tables 1-2 and Fig. 2")
    ap.add_argument("--paper", action="store_true")
    ap.add_argument("--json", type=Path, default=None, help="write the numbers as JSON")
    ap.add_argument("--plot", type=Path, default=None, help="draw Fig. 2 (.pdf, .svg or .png)")
    a, extra = ap.parse_known_args(argv)
    if extra:  # one line, not ignored: every axle, both loads and 5 km/h are what the paper's tables are
        bad = next((x.split("=")[0] for x in extra if x.startswith("-")), extra[0])
        print(f"evaluate.py --paper: error: {bad} is not an option of --paper, which reproduces the paper's fixed "
              f"set-up (every axle, both loads, {SPEED_KMH:g} km/h); it takes only --json PATH and --plot PATH",
              file=sys.stderr)
        return 2
    if a.plot is not None:
        try:
            check_format(a.plot)
        except ValueError as e:
            print(f"evaluate.py --paper: error: {e}", file=sys.stderr)
            return 2
    for opt, path in (("--json", a.json), ("--plot", a.plot)):
        err = path is not None and check_writable(path, opt)
        if err:
            print(f"evaluate.py --paper: error: {err}", file=sys.stderr)
            return 2
    t0 = time.perf_counter()
    doc = compute()
    el = time.perf_counter() - t0
    print(format_tables(doc))
    print(f"\n(frequency-domain analysis of 8 configurations in {el:.2f} s)")
    jobs = []
    if a.json is not None:
        jobs.append((a.json, lambda: (atomic_write(a.json, json.dumps(doc, indent=1)), print(f"wrote {a.json}"))))
    if a.plot is not None:
        jobs.append((a.plot, lambda: (plot_fig2(a.plot), print(f"wrote {a.plot}"))))
    errors = write_all(jobs, log=lambda m: print(f"evaluate.py --paper: error: {m}", file=sys.stderr))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
