"""Figures fit for print (matplotlib, Agg canvas, no pyplot state): seat-acceleration PSDs,
their one-third-octave band view and the paper's Fig. 2.

Print rules, the same for every figure: 7 in wide (a two-column journal page), every text
>= 7 pt, at most 4 lines per panel (more controllers are spread over several rows of panels,
each row repeating the reference, e.g. passive); the file type is the path's extension
(.pdf, .svg, .png; PNG at 300 dpi); colours from the Okabe-Ito palette.  Units: frequency Hz; PSDs (m/s^2)^2/Hz for x, y, z,
(rad/s^2)^2/Hz for roll, pitch; band rms m/s^2, rad/s^2.
"""

from __future__ import annotations

import io
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .files import atomic_write

WIDTH_IN = 7.0
MIN_FONT_PT = 7.0
MAX_LINES = 4
FORMATS = (".pdf", ".svg", ".png")
PNG_DPI = 300
#: the Okabe-Ito colour-blind-safe palette (Okabe & Ito 2008), black first: every figure's colours
OKABE_ITO = ("#000000", "#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7")
AXES = ("x", "y", "z", "roll", "pitch")
UNITS = ("(m/s²)²/Hz",) * 3 + ("(rad/s²)²/Hz",) * 2
RMS_UNITS = ("m/s²",) * 3 + ("rad/s²",) * 2
STYLE = {"font.size": 7.5, "axes.titlesize": 7.5, "axes.labelsize": 7.5, "xtick.labelsize": 7.0,
         "ytick.labelsize": 7.0, "legend.fontsize": 7.0, "figure.titlesize": 8.0, "lines.linewidth": 1.0,
         "axes.linewidth": 0.6, "grid.linewidth": 0.4, "savefig.bbox": "standard"}
#: line styles of the controllers of one panel (the reference first: black, solid)
_STYLES = (dict(color=OKABE_ITO[0], lw=1.3), dict(color=OKABE_ITO[6], ls="--"), dict(color=OKABE_ITO[5], ls="-."),
           dict(color=OKABE_ITO[3], ls=":", lw=1.3))
#: markers of the controllers of a scatter (with the palette's colours after black)
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


@contextmanager
def _style():
    import matplotlib

    with matplotlib.rc_context(STYLE):
        yield


def new_figure(nrows: int, ncols: int, row_in: float, top_in: float = 0.75, bottom_in: float = 0.45,
               left_in: float = 0.6, right_in: float = 0.1, wspace: float = 0.45, hspace: float = 0.3):
    """A Figure on an Agg canvas, 7 in wide, with an (nrows, ncols) array of axes in fixed
    margins (inches; a fixed layout is several times faster to draw than a constrained one)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h = top_in + nrows * row_in + bottom_in
    fig = Figure(figsize=(WIDTH_IN, h))
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=left_in / WIDTH_IN, right=1 - right_in / WIDTH_IN, bottom=bottom_in / h,
                        top=1 - top_in / h, wspace=wspace, hspace=hspace)
    axs = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axs


def check_format(path) -> str:
    """The file type of ``path`` (its extension), or ValueError naming the ones supported."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise ValueError(f"cannot draw {str(path)!r}: unknown figure type {ext or '(none)'!r}; use {', '.join(FORMATS)}")
    return ext


def save(fig, path) -> Path:
    """Write ``fig`` in the format of the extension of ``path``, atomically
    (:func:`torsioride_env.files.atomic_write`: drawn in memory, then the file complete or absent)."""
    ext = check_format(path)
    buf = io.BytesIO()
    with _style():
        fig.savefig(buf, format=ext[1:], dpi=PNG_DPI)
    atomic_write(path, buf.getvalue())
    return Path(path)


def groups(names: list[str], ref: str | None = "passive", max_lines: int = MAX_LINES) -> list[list[str]]:
    """Split controller names into panels of at most ``max_lines`` lines, ``ref`` first in each."""
    rest = [n for n in names if n != ref]
    head = [ref] if ref in names else []
    k = max_lines - len(head)
    if not rest:
        return [head]
    return [head + rest[i:i + k] for i in range(0, len(rest), k)]


def welch_psd(x: np.ndarray, fs: float, segment_s: float = 10.0):
    """One-sided PSD of signals (E, T, k), Welch (Hann, 50 % overlap, ``segment_s`` segments,
    averaged over the E episodes): (f (F,), P (F, k))."""
    from scipy.signal import welch

    x = np.asarray(x, float)
    nper = min(x.shape[1], int(round(segment_s * fs)))
    f, P = welch(x, fs=fs, nperseg=nper, axis=1)
    return f, P.mean(axis=0)


def third_octave(f: np.ndarray, P: np.ndarray, f_lo: float = 0.5, f_hi: float = 40.0):
    """One-third-octave band rms of a PSD P (F, k) on frequencies f (F,): base-10 bands of
    centre 10^(n/10) Hz between ``f_lo`` and ``f_hi`` (edges centre * 10^(+-1/20)), the power
    of each band being the integral of P over it (trapezoid, interpolated at the edges).
    Returns (centres (B,), rms (B, k)); bands above the last frequency are left out."""
    f = np.asarray(f, float)
    P = np.asarray(P, float).reshape(len(f), -1)
    n = np.arange(np.ceil(10 * np.log10(f_lo) - 1e-9), np.floor(10 * np.log10(f_hi) + 1e-9) + 1)
    fc = 10.0 ** (n / 10.0)
    lo, hi = fc * 10 ** (-1 / 20), fc * 10 ** (1 / 20)
    keep = hi <= f[-1]
    fc, lo, hi = fc[keep], lo[keep], hi[keep]
    cum = np.vstack([np.zeros((1, P.shape[1])), np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(f)[:, None], axis=0)])
    band = np.stack([np.interp(hi, f, cum[:, j]) - np.interp(lo, f, cum[:, j]) for j in range(P.shape[1])], axis=1)
    return fc, np.sqrt(np.maximum(band, 0.0))


def _sparse_log_ticks(ax) -> None:
    """At most ~4 labelled decades on a log y axis and no minor y ticks (a dense log axis costs
    most of a figure's drawing time and only clutters a print panel)."""
    from matplotlib.ticker import LogLocator, NullLocator

    if ax.get_yscale() == "log":
        ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=4))
        ax.yaxis.set_minor_locator(NullLocator())


def _grid(spectra: dict, ref: str | None, title: str, ylabel: str, units, plot_one):
    """Rows of panels (controllers grouped, ``ref`` in each row) x the five seat axes (units in
    the column titles)."""
    rows = groups(list(spectra), ref)
    with _style():
        fig, axs = new_figure(len(rows), len(AXES), 1.55, right_in=1.05, wspace=0.5, hspace=0.35)
        for r, names in enumerate(rows):
            for k, a in enumerate(AXES):
                ax = axs[r, k]
                for name, st in zip(names, _STYLES):
                    plot_one(ax, spectra[name], k, name, st)
                ax.grid(True, which="major", alpha=0.3)
                _sparse_log_ticks(ax)
                if r == 0:
                    ax.set_title(f"seat {a}\n{units[k]}")
                if r == len(rows) - 1:
                    ax.set_xlabel("frequency (Hz)")
                if k == 0:
                    ax.set_ylabel(ylabel)
            axs[r, len(AXES) - 1].legend(loc="center left", bbox_to_anchor=(1.03, 0.5), frameon=False,
                                         handlelength=2.0, borderaxespad=0.0)
        fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top")
    return fig


def psd_figure(spectra: dict, title: str, ref: str | None = "passive", weighted: bool = False,
               f_range=(0.3, 50.0)):
    """PSD panels: ``spectra`` {controller: (f (F,), P (F, 5))}, log-log; below each row of
    panels, with a reference, the ratio of every PSD to the reference's (log scale, 0.25-4: a
    20 % difference that six decades of PSD hide is visible there)."""
    def one(ax, sp, k, name, st):
        f, P = sp
        m = (f >= f_range[0]) & (f <= f_range[1])
        ax.loglog(f[m], P[m, k], label=name, **st)
        ax.set_xlim(*f_range)
        top = max(ax.get_ylim()[1], float(P[m, k].max()) * 2)
        ax.set_ylim(top * 1e-6, top)  # six decades: the part that matters for the rms

    label = "weighted PSD" if weighted else "PSD"
    if ref not in spectra or len(spectra) < 2:
        return _grid(spectra, ref, title, label, UNITS, one)
    rows = groups(list(spectra), ref)
    fr, Pr = spectra[ref]
    with _style():
        fig, axs = new_figure(2 * len(rows), len(AXES), 1.2, right_in=1.05, wspace=0.5, hspace=0.35)
        for r, names in enumerate(rows):
            for k, a in enumerate(AXES):
                ax, rx = axs[2 * r, k], axs[2 * r + 1, k]
                for name, st in zip(names, _STYLES):
                    one(ax, spectra[name], k, name, st)
                    f, P = spectra[name]
                    m = (f >= f_range[0]) & (f <= f_range[1])
                    ratio = P[m, k] / np.maximum(np.interp(f[m], fr, Pr[:, k]), 1e-300)
                    rx.semilogx(f[m], ratio, label=name, **st)
                rx.set_yscale("log")
                rx.set_ylim(0.25, 4.0)
                rx.set_yticks([0.25, 0.5, 1, 2, 4], ["0.25", "0.5", "1", "2", "4"])
                rx.minorticks_off()
                rx.set_xlim(*f_range)
                for x in (ax, rx):
                    x.grid(True, which="major", alpha=0.3)
                _sparse_log_ticks(ax)
                ax.tick_params(labelbottom=False)
                if r == 0:
                    ax.set_title(f"seat {a}\n{UNITS[k]}")
                if r == len(rows) - 1:
                    rx.set_xlabel("frequency (Hz)")
                if k == 0:
                    ax.set_ylabel(label)
                    rx.set_ylabel(f"ratio to {ref}")
            axs[2 * r, len(AXES) - 1].legend(loc="center left", bbox_to_anchor=(1.03, 0.5), frameon=False,
                                             handlelength=2.0, borderaxespad=0.0)
        fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top")
    return fig


#: ISO 2631-1:1997 Annex C, likely comfort reactions to the overall vibration total value (m/s^2;
#: the ranges overlap in the standard)
ISO_COMFORT = (("not uncomfortable", 0.0, 0.315), ("a little uncomfortable", 0.315, 0.63),
               ("fairly uncomfortable", 0.5, 1.0), ("uncomfortable", 0.8, 1.6),
               ("very uncomfortable", 1.25, 2.5), ("extremely uncomfortable", 2.0, np.inf))


def _comfort_bands(ax, label: bool) -> None:
    """ISO 2631-1 Annex C comfort ranges as shaded horizontal bands (translational axes, m/s^2)."""
    lo_ax, hi_ax = ax.get_ylim()
    hi_ax = max(hi_ax, 0.8)  # at least the first two thresholds (0.315, 0.63 m/s^2) in view
    for i, (name, lo, hi) in enumerate(ISO_COMFORT[1:], start=1):
        ax.axhspan(lo, min(hi, 1e3), color=OKABE_ITO[6], alpha=0.06 * i, lw=0, zorder=0)
        if label and lo_ax < lo < hi_ax:
            ax.text(0.03, lo, name, transform=ax.get_yaxis_transform(), fontsize=MIN_FONT_PT, va="bottom",
                    color=OKABE_ITO[6])
    ax.set_ylim(lo_ax, hi_ax)


def octave_figure(bands: dict, title: str, ref: str | None = "passive", weighted: bool = True):
    """One-third-octave band rms panels: ``bands`` {controller: (centres (B,), rms (B, 5))}; on
    the translational axes (x, y, z) the ISO 2631-1 Annex C comfort ranges of the overall value
    (:data:`ISO_COMFORT`, shaded; a band's rms is a lower bound of the overall value)."""
    names = list(bands)

    def one(ax, b, k, name, st):
        fc, rms = b
        ax.step(fc, rms[:, k], where="mid", label=name, **st)
        ax.set_xscale("log")
        ax.set_yscale("log")
        last = [n for g in groups(names, ref) for n in g if g.index(n) == len(g) - 1]
        if k < 3 and name in last:  # after the panel's last line: its y range is set
            _comfort_bands(ax, label=False)

    return _grid(bands, ref, title, "weighted band rms" if weighted else "band rms", RMS_UNITS, one)


def fig2_figure(f: np.ndarray, psd: dict, title: str):
    """The paper's Fig. 2: seat PSDs x, y, z, roll (2 x 2 panels) of ``psd`` {set-up: (F, >= 4)}."""
    titles = ("a) longitudinal (x)", "b) lateral (y)", "c) vertical (z)", "d) roll")
    with _style():
        fig, axs = new_figure(2, 2, 2.1, top_in=0.5, left_in=0.75, wspace=0.3, hspace=0.45)
        for name, st in zip(psd, _STYLES):
            for k, ax in enumerate(axs.flat):
                ax.plot(f, psd[name][:, k], label=name, **st)
        for k, ax in enumerate(axs.flat):
            ax.set_title(titles[k])
            ax.set_xlabel("frequency (Hz)")
            ax.set_ylabel("PSD " + UNITS[k if k < 3 else 3])
            ax.set_xlim(0, float(f[-1]))
            ax.grid(alpha=0.3)
            ax.legend(frameon=False)
        fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top")
    return fig


def seat_figures(signals: dict, path, title: str, ref: str | None = "passive") -> list[Path]:
    """The three print figures of an evaluation: ``signals`` {controller: {"t": (T,) s from the
    episode start, sample k at (k + 1) dt, "seat_weighted", "seat_band_limited": (E, T, 5)}}.
    Writes ``path`` (PSDs of the band-limited signals), ``STEM_weighted.EXT`` (PSDs of the
    ISO-weighted signals) and ``STEM_third_octave.EXT`` (weighted one-third-octave band rms);
    returns the paths."""
    path = Path(path)
    check_format(path)
    fs = {n: 1.0 / float(s["t"][0]) for n, s in signals.items()}
    unw = {n: welch_psd(s["seat_band_limited"], fs[n]) for n, s in signals.items()}
    wtd = {n: welch_psd(s["seat_weighted"], fs[n]) for n, s in signals.items()}
    nyq = 0.5 * min(fs.values())
    top = min(50.0, nyq)
    bands = {n: third_octave(*sp, f_hi=min(40.0, nyq)) for n, sp in wtd.items()}
    out = [path, path.with_name(f"{path.stem}_weighted{path.suffix}"),
           path.with_name(f"{path.stem}_third_octave{path.suffix}")]
    figs = [psd_figure(unw, f"Seat acceleration PSD (band-limited 0.4-100 Hz), {title}", ref, False, (0.3, top)),
            psd_figure(wtd, f"ISO 2631-1 weighted seat acceleration PSD, {title}", ref, True, (0.3, top)),
            octave_figure(bands, f"Weighted one-third-octave band rms, {title}\nshaded (x, y, z): ISO 2631-1 Annex C "
                                 "comfort ranges from 0.315 (a little uncomfortable), 0.5, 0.8, 1.25, 2 m/s²", ref)]
    for fig, p in zip(figs, out):
        save(fig, p)
    return out


def pareto_figure(curve: dict, factors, points: dict, title: str, labels: dict):
    """The trade-off of ``evaluate.py --pareto``: A(8) against ``road_holding.dlc_rms`` (left) and
    against ``travel.rms_rad`` (right).  ``curve`` {metric: values over the constant-damping
    levels ``factors`` (x nominal)}, ``points`` {controller: {metric: value}}, ``labels`` {metric: axis label}."""
    xs = ("road_holding.dlc_rms", "travel.rms_rad")
    with _style():
        fig, axs = new_figure(1, 2, 2.6, top_in=0.5, bottom_in=0.5, right_in=1.5, wspace=0.3)
        for ax, xm in zip(axs[0], xs):
            ax.plot(curve[xm], curve["A8"], color=OKABE_ITO[0], lw=1.0, marker=".", ms=3,
                    label="constant damping")
            for f, x, y in zip(factors, curve[xm], curve["A8"]):
                if any(abs(f - g) < 1e-9 * g for g in (0.1, 1.0, 10.0)):
                    ax.annotate(f"{f:g}x", (x, y), xytext=(3, 3), textcoords="offset points", fontsize=7)
            for k, (name, p) in enumerate(points.items()):
                ax.plot([p[xm]], [p["A8"]], ls="none", marker=_MARKERS[k % len(_MARKERS)], ms=5,
                        color=OKABE_ITO[1 + k % (len(OKABE_ITO) - 1)], label=name)
            ax.set_xlabel(labels[xm])
            ax.set_ylabel(labels["A8"])
            ax.grid(alpha=0.3)
        axs[0, 1].legend(loc="center left", bbox_to_anchor=(1.03, 0.5), frameon=False, borderaxespad=0.0)
        fig.suptitle(title, y=1 - 0.08 / fig.get_figheight(), va="top")
    return fig
