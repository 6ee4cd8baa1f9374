"""The benchmark figure's bars: the change of A(8) of every controller with its paired 95 %
interval, coloured by verdict (Okabe-Ito: bluish green beats, vermillion worse, grey hatched tie).
Units: changes in % of A(8)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from torsioride_env.files import atomic_write


#: bar colours of the figure (Okabe-Ito: bluish green, vermillion, grey; ties also hatched)
VERDICT_COLOURS = {"beats": "#009E73", "worse": "#D55E00", "tie": "#BBBBBB"}

def _bars(ax, rs, key: str, ylabel: str) -> None:
    """Bars of ``r[key]`` ({mean, ci, verdict}) with their paired 95 % intervals."""
    x = np.arange(len(rs))
    m = np.array([r[key]["mean"] for r in rs])
    ci = [r[key]["ci"] or [r[key]["mean"]] * 2 for r in rs]
    err = np.array([[mi - c[0] for mi, c in zip(m, ci)], [c[1] - mi for mi, c in zip(m, ci)]]).reshape(2, len(rs))
    verd = [r[key].get("verdict") or r.get("verdict") or "tie" for r in rs]
    bars = ax.bar(x, m, yerr=err, capsize=3, color=[VERDICT_COLOURS.get(v, "#BBBBBB") for v in verd],
                  edgecolor="k", lw=0.6)
    for b, v in zip(bars, verd):
        if v == "tie":
            b.set_hatch("//")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, [r["name"] for r in rs], rotation=60, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)

def figure_panels(panels: list[tuple], path, note: str = "", versus: str | None = "lqg") -> None:
    """One column per (title, rows): on top a bar per row but passive (change of A(8) against
    passive, %) with its paired 95 % interval, coloured by verdict; below it, where rows carry a
    ``versus`` change (against ``versus``, e.g. ``lqg``), the same against that law."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lower = versus is not None and any(r.get("versus") for _, rows in panels for r in rows)
    ncol = min(3, len(panels))
    nset = -(-len(panels) // ncol)
    per = 2 if lower else 1
    fig, axs = plt.subplots(nset * per, ncol, figsize=(4.2 * ncol, 3.8 * nset * per + (0.3 if note else 0)),
                            squeeze=False)
    for ax in axs.flat:
        ax.set_visible(False)
    for k, (name, panel_rows) in enumerate(panels):
        top = axs[(k // ncol) * per, k % ncol]
        top.set_visible(True)
        rs = [dict(r, change=dict(r["change"], verdict=r.get("verdict") or "tie")) for r in panel_rows
              if r["name"] != "passive" and r.get("change") is not None]
        _bars(top, rs, "change", "A(8) change vs passive, %")
        top.set_title(name, fontsize=8)
        vs = [r for r in panel_rows if r.get("versus")]
        if lower and vs:
            low = axs[(k // ncol) * per + 1, k % ncol]
            low.set_visible(True)
            _bars(low, vs, "versus", f"A(8) change vs {versus}, %")
    fig.suptitle("TorsioRide benchmark: change of A(8), paired 95 % CI (bluish green: beats, vermillion: worse, "
                 f"hatched: tie){'; lower panels against ' + versus if lower else ''}", fontsize=8)
    if note:
        fig.text(0.5, 0.005, note, ha="center", va="bottom", fontsize=6)
    fig.tight_layout(rect=(0, 0.03 if note else 0, 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".").lower() or "png", dpi=300)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
