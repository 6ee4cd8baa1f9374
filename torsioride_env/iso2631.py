"""ISO 2631-1:1997 frequency weightings built from their analog definitions.

Units
-----
* Frequencies are in Hz everywhere in the public API (``f_hz``, ``fs_hz``).
  Analog models (``analog_zpk``, ``analog_tf``, ``analog_ss``) are in the
  Laplace variable ``s`` in rad/s.
* Weightings are dimensionless gains: a translational acceleration in m/s^2
  (Wk, Wd, Wc, Wj, Wf, "band") or a rotational acceleration in rad/s^2 (We)
  comes out in the same unit.

Definition (ISO 2631-1:1997 Annex A, identical to ISO 8041 Table 3.1)
----------------------------------------------------------------------
Every weighting is the product of four analog sections (w_i = 2 pi f_i)::

    high pass  Hh(s) = s^2 / (s^2 + w1 s/Q1 + w1^2)                Q1 = 1/sqrt(2)
    low pass   Hl(s) = w2^2 / (s^2 + w2 s/Q2 + w2^2)               Q2 = 1/sqrt(2)
    a-v trans. Ht(s) = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)
    upw. step  Hs(s) = (s^2 + w5 s/Q5 + w5^2) / (s^2 + w6 s/Q6 + w6^2)
    W(s) = K * Hh * Hl * Ht * Hs

An infinite f3 removes the numerator term of Ht, f3 = f4 = inf removes Ht,
f5 = f6 = inf removes Hs.  Note Hs has DC gain (f5/f6)^2 and unit gain at high
frequency (this is what makes Wk ~ 0.5 below 2 Hz as in Table 3).

Parameter table (source: ISO 2631-1:1997 Table A.1, as reproduced in ISO
8041:2005 Table 3.1 -- transcribed from the Larson Davis HVM200 Reference
Manual, Table 3.1 "Parameters and transfer functions of the frequency
weightings (source: ISO 8041)")::

    name  f1    f2    f3    f4    Q4    f5      Q5    f6    Q6    K
    Wk    0.4   100   12.5  12.5  0.63  2.37    0.91  3.35  0.91  1
    Wd    0.4   100   2     2     0.63  inf     -     inf   -     1
    We    0.4   100   1     1     0.63  inf     -     inf   -     1
    Wc    0.4   100   8     8     0.63  inf     -     inf   -     1
    Wj    0.4   100   inf   inf   -     3.75    0.91  5.32  0.91  1
    Wf    0.08  0.63  inf   0.25  0.86  0.0625  0.80  0.10  0.80  1
    band  0.4   100   inf   inf   -     inf     -     inf   -     1

Check against the standard's Tables 3/4: evaluated at the *nominal*
one-third-octave centres (0.1, 0.125, 0.16, ... 80 Hz) these formulas reproduce
the tabulated factors to <= 0.4 % (Wf <= 0.9 %, 2-digit entries); at the exact
centres 10^(n/10) the deviation reaches ~1.9 %.  Table 3 lists Wd(10 Hz) =
0.212 whereas the formula gives 0.202 (see tests/test_iso2631.py).

"band" is not an ISO weighting: it is the band-limiting part (Hh * Hl with
f1 = 0.4 Hz, f2 = 100 Hz) alone.  **This project uses "band" as its single
definition of "unweighted" rms** (ISO 2631-1 measures unweighted values over
the same band-limited range), so "unweighted" numbers are comparable to the
weighted ones.

Discrete-time filters
---------------------
``discrete_sos`` applies the bilinear transform section by section with every
characteristic frequency (f1..f6) pre-warped, so each section's corner /
resonance frequency is exact in the digital filter.  Pre-warping requires all
finite f_i < fs/2; for weightings with f2 = 100 Hz this means fs > 200 Hz,
otherwise ``ValueError`` is raised (use ``analog_ss`` with an exact
discretisation instead for lower sample rates).  Magnitude is close to the
analog one well below Nyquist (< 2 % relative up to min(fs/20, 80 Hz)); the
phase of the 100 Hz low-pass section is strongly warped when fs is only a few
times 100 Hz, so use ``analog_ss`` when phase matters.

Helpers: ``rms``, ``vector_sum`` (ISO 2631-1 eq. 10 with k factors),
``a8`` (daily exposure A(8) = a_v sqrt(T/8 h), default T = 4 h as in Chai,
Rakheja, Shangguan), ``weighted_rms_from_psd``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

__all__ = [
    "WEIGHTINGS",
    "WeightingParams",
    "weighting_params",
    "frequency_response",
    "analog_zpk",
    "analog_tf",
    "analog_ss",
    "discrete_sos",
    "StreamingWeighting",
    "weight_signal",
    "rms",
    "vector_sum",
    "K_XY",
    "COMFORT_WEIGHTS",
    "a8",
    "weighted_rms_from_psd",
]

_INF = math.inf
_Q_BUTTER = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class WeightingParams:
    """Annex A parameters of one weighting (frequencies in Hz)."""

    name: str
    f1: float
    f2: float
    f3: float = _INF
    f4: float = _INF
    q4: float = 1.0
    f5: float = _INF
    q5: float = 1.0
    f6: float = _INF
    q6: float = 1.0
    k: float = 1.0
    q1: float = _Q_BUTTER
    q2: float = _Q_BUTTER


_PARAMS: dict[str, WeightingParams] = {
    p.name: p
    for p in (
        WeightingParams("Wk", 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
        WeightingParams("Wd", 0.4, 100.0, 2.0, 2.0, 0.63),
        WeightingParams("We", 0.4, 100.0, 1.0, 1.0, 0.63),
        WeightingParams("Wc", 0.4, 100.0, 8.0, 8.0, 0.63),
        WeightingParams("Wj", 0.4, 100.0, _INF, _INF, 1.0, 3.75, 0.91, 5.32, 0.91),
        WeightingParams("Wf", 0.08, 0.63, _INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80),
        WeightingParams("band", 0.4, 100.0),
    )
}

WEIGHTINGS: tuple[str, ...] = tuple(_PARAMS)


def weighting_params(name: str) -> WeightingParams:
    """Return the (frozen) Annex A parameters of weighting ``name``."""
    try:
        return _PARAMS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown weighting {name!r}; allowed names: {', '.join(WEIGHTINGS)}"
        ) from None


# ---------------------------------------------------------------------------
# Second-order sections in s (rad/s):  (b2 s^2 + b1 s + b0)/(s^2 + a1 s + a0)
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class _Biquad:
    b2: float
    b1: float
    b0: float
    w0: float  # natural frequency of the poles, rad/s
    q: float  # pole quality factor (a1 = w0/q, a0 = w0^2)

    def eval(self, s: np.ndarray) -> np.ndarray:
        num = (self.b2 * s + self.b1) * s + self.b0
        den = (s + self.w0 / self.q) * s + self.w0 * self.w0
        return num / den


def _sections(p: WeightingParams, warp=None) -> tuple[list[_Biquad], float]:
    """Analog sections of ``p``; ``warp`` maps a frequency in Hz to rad/s."""
    if warp is None:
        def warp(f):  # noqa: E306
            return 2.0 * math.pi * f

    secs: list[_Biquad] = []
    w1, w2 = warp(p.f1), warp(p.f2)
    secs.append(_Biquad(1.0, 0.0, 0.0, w1, p.q1))  # high pass
    secs.append(_Biquad(0.0, 0.0, w2 * w2, w2, p.q2))  # low pass
    if math.isfinite(p.f4):  # a-v transition
        w4 = warp(p.f4)
        b1 = w4 * w4 / warp(p.f3) if math.isfinite(p.f3) else 0.0
        secs.append(_Biquad(0.0, b1, w4 * w4, w4, p.q4))
    if math.isfinite(p.f6):  # upward step
        w5, w6 = warp(p.f5), warp(p.f6)
        secs.append(_Biquad(1.0, w5 / p.q5, w5 * w5, w6, p.q6))
    return secs, float(p.k)


def _check_freqs(f_hz) -> np.ndarray:
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)):
        raise ValueError("frequencies must be finite")
    if np.any(f < 0):
        raise ValueError("frequencies must be >= 0 Hz")
    return f


def frequency_response(name: str, f_hz) -> np.ndarray:
    """Complex analog response W(j 2 pi f); same shape as ``f_hz`` (Hz, >= 0)."""
    p = weighting_params(name)
    f = _check_freqs(f_hz)
    s = 2j * np.pi * f
    secs, k = _sections(p)
    h = np.full(f.shape, k, dtype=complex)
    for sec in secs:
        h = h * sec.eval(s)
    return h


def _section_zpk(sec: _Biquad):
    num = np.trim_zeros(np.array([sec.b2, sec.b1, sec.b0]), "f")
    zeros = np.roots(num) if num.size > 1 else np.array([], dtype=complex)
    gain = num[0]
    poles = np.roots([1.0, sec.w0 / sec.q, sec.w0 * sec.w0])
    return zeros, poles, gain


def analog_zpk(name: str):
    """(zeros, poles, gain) of the full weighting in s (rad/s)."""
    secs, k = _sections(weighting_params(name))
    zs, ps, g = [], [], k
    for sec in secs:
        z, pl, gk = _section_zpk(sec)
        zs.append(z)
        ps.append(pl)
        g *= gk
    return (
        np.concatenate(zs).astype(complex),
        np.concatenate(ps).astype(complex),
        float(g),
    )


def analog_tf(name: str):
    """(b, a) polynomial coefficients in s (rad/s), descending powers.

    High-order polynomials are badly conditioned; prefer ``analog_ss``/``analog_zpk``
    for numerical work.
    """
    z, p, k = analog_zpk(name)
    b, a = signal.zpk2tf(z, p, k)
    return np.real(b), np.real(a)


def _section_ss(sec: _Biquad):
    """Well-scaled realisation: states are O(input), A entries O(w0)."""
    w0, q = sec.w0, sec.q
    # normalise s' = s / w0:  H = d + (c1 s' + c0) / (s'^2 + s'/q + 1)
    nb2 = sec.b2
    nb1 = sec.b1 / w0
    nb0 = sec.b0 / (w0 * w0)
    d = nb2
    A = w0 * np.array([[0.0, 1.0], [-1.0, -1.0 / q]])
    B = w0 * np.array([[0.0], [1.0]])
    C = np.array([[nb0 - nb2, nb1 - nb2 / q]])
    D = np.array([[d]])
    return A, B, C, D


def analog_ss(name: str):
    """Continuous-time state space (A, B, C, D) of the full weighting (SISO).

    Built as a series cascade of scaled 2nd-order sections (first section acts
    first on the input), so A is block lower-triangular with entries of the
    order of the section frequencies in rad/s.  ``x' = A x + B u, y = C x + D u``.
    """
    A, B, C, D, _ = _cascade(weighting_params(name))
    return A, B, C, D


def analog_ss_band_tap(name: str):
    """:func:`analog_ss` plus ``C_band`` (1 x n): the output of the cascade's first two sections.

    The first two sections are the band-limiting filter Hh * Hl (ISO 2631-1 factorises every
    weighting as H = Hh Hl Ht Hs).  When they equal the ``"band"`` filter (f1 = 0.4 Hz,
    f2 = 100 Hz, Q = 1/sqrt 2, as for Wk, Wd, We, Wc, Wj), ``C_band x`` is exactly the
    band-limited ("unweighted") signal, with no states of its own; ``ValueError`` otherwise.
    """
    p, b = weighting_params(name), weighting_params("band")
    if (p.f1, p.f2, p.q1, p.q2) != (b.f1, b.f2, b.q1, b.q2):
        raise ValueError(f"weighting {name!r} does not share the band-limiting filter of 'band'")
    return _cascade(p)


def _cascade(p: WeightingParams):
    secs, k = _sections(p)
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.array([[1.0]])
    C_band = None
    for i, sec in enumerate(secs):
        a2, b2, c2, d2 = _section_ss(sec)
        n1 = A.shape[0]
        An = np.zeros((n1 + 2, n1 + 2))
        An[:n1, :n1] = A
        An[n1:, :n1] = b2 @ C
        An[n1:, n1:] = a2
        Bn = np.vstack([B, b2 @ D])
        Cn = np.hstack([d2 @ C, c2])
        Dn = d2 @ D
        A, B, C, D = An, Bn, Cn, Dn
        if i == 1:  # after the high pass and the low pass: the band-limited signal (gain 1)
            if np.any(D != 0):
                raise ValueError("the band-limiting sections must be strictly proper")
            C_band = C.copy()
    n = A.shape[0]
    C_band = np.hstack([C_band, np.zeros((1, n - C_band.shape[1]))])
    # distribute K over output
    return A, B, k * C, k * D, C_band


# ---------------------------------------------------------------------------
# Discrete time
# ---------------------------------------------------------------------------
def discrete_sos(name: str, fs_hz: float) -> np.ndarray:
    """Second-order sections (scipy ``sos`` layout) at sample rate ``fs_hz``.

    Bilinear transform per section with pre-warping of every characteristic
    frequency f1..f6.  Raises ``ValueError`` unless all finite f_i < fs/2
    (i.e. fs > 200 Hz for the f2 = 100 Hz weightings).
    """
    p = weighting_params(name)
    fs = float(fs_hz)
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError("fs_hz must be a positive finite number")
    fmax = max(f for f in (p.f1, p.f2, p.f3, p.f4, p.f5, p.f6) if math.isfinite(f))
    if fs <= 2.0 * fmax:
        raise ValueError(
            f"fs_hz={fs:g} too low for weighting {name!r}: pre-warped bilinear "
            f"transform needs fs > 2*{fmax:g} Hz = {2 * fmax:g} Hz (the band-limiting "
            f"/ characteristic frequency must lie below Nyquist); discretise "
            f"analog_ss() exactly instead"
        )

    def warp(f):
        return 2.0 * fs * math.tan(math.pi * f / fs)

    secs, k = _sections(p, warp=warp)
    rows = []
    for sec in secs:
        bz, az = signal.bilinear(
            [sec.b2, sec.b1, sec.b0], [1.0, sec.w0 / sec.q, sec.w0 * sec.w0], fs=fs
        )
        bz = np.concatenate([np.zeros(3 - len(bz)), bz]) if len(bz) < 3 else bz
        az = np.concatenate([np.zeros(3 - len(az)), az]) if len(az) < 3 else az
        rows.append(np.concatenate([bz / az[0], az / az[0]]))
    sos = np.array(rows, dtype=float)
    sos[0, :3] *= k
    return sos


class StreamingWeighting:
    """Causal streaming weighting filter with its own state.

    Configuration (``name``, ``fs_hz``, ``n_channels``, ``sos``) is fixed at
    construction; only the internal filter state changes with ``step``/``process``.
    """

    __slots__ = ("_name", "_fs", "_nch", "_sos", "_zi")

    def __init__(self, name: str, fs_hz: float, n_channels: int = 1):
        n_channels = int(n_channels)
        if n_channels < 1:
            raise ValueError("n_channels must be >= 1")
        self._name = weighting_params(name).name
        self._fs = float(fs_hz)
        self._nch = n_channels
        sos = discrete_sos(name, fs_hz)
        self._sos = sos  # private; the public property returns a copy
        self._zi = np.zeros((sos.shape[0], 2, n_channels))

    name = property(lambda self: self._name)
    fs_hz = property(lambda self: self._fs)
    n_channels = property(lambda self: self._nch)
    sos = property(lambda self: self._sos.copy())

    @property
    def state(self) -> np.ndarray:
        """Copy of the filter state, shape (n_sections, 2, n_channels)."""
        return self._zi.copy()

    def reset(self) -> None:
        self._zi[...] = 0.0

    def process(self, block) -> np.ndarray:
        """Filter ``block`` of shape (T, n_channels); returns same shape."""
        x = np.asarray(block, dtype=float)
        if x.ndim != 2 or x.shape[1] != self._nch:
            raise ValueError(f"block must have shape (T, {self._nch}), got {x.shape}")
        if x.shape[0] == 0:
            return np.zeros_like(x)
        y, self._zi = signal.sosfilt(self._sos, x, axis=0, zi=self._zi)
        return y

    def step(self, x) -> np.ndarray:
        """Filter one sample per channel, ``x`` shape (n_channels,)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self._nch,):
            raise ValueError(f"x must have shape ({self._nch},), got {x.shape}")
        return self.process(x[None, :])[0]


def weight_signal(name: str, x, fs_hz: float, axis: int = 0) -> np.ndarray:
    """Offline weighting of ``x`` (zero initial state) along ``axis``."""
    sos = discrete_sos(name, fs_hz)
    return signal.sosfilt(sos, np.asarray(x, dtype=float), axis=axis)


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------
def rms(x, axis=0):
    """Root mean square along ``axis``."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.mean(x * x, axis=axis))


#: multiplying factor k of the horizontal seat axes x and y in the vibration total value
#: (ISO 2631-1:1997 clause 7.2.3, health, seated; k = 1.0 for z)
K_XY = 1.4
#: (k_x^2, k_y^2, k_z^2): the weights of the squared weighted seat accelerations in the
#: environment's comfort reward and in the LQR comfort cost (1.4^2 written as the exact decimal)
COMFORT_WEIGHTS = (1.96, 1.96, 1.0)


def vector_sum(awx, awy, awz, kx: float = K_XY, ky: float = K_XY, kz: float = 1.0):
    """Vibration total value a_v = sqrt((kx awx)^2 + (ky awy)^2 + (kz awz)^2)."""
    awx, awy, awz = (np.asarray(a, dtype=float) for a in (awx, awy, awz))
    return np.sqrt((kx * awx) ** 2 + (ky * awy) ** 2 + (kz * awz) ** 2)


def a8(a_v, exposure_hours: float = 4.0):
    """Daily exposure A(8) = a_v * sqrt(T / 8 h); default T = 4 h."""
    if not exposure_hours >= 0:
        raise ValueError("exposure_hours must be >= 0")
    return np.asarray(a_v, dtype=float) * math.sqrt(exposure_hours / 8.0)


def weighted_rms_from_psd(name: str, f_hz, psd) -> float:
    """sqrt(trapezoid(|W(f)|^2 psd, f)) for a one-sided PSD ((unit)^2/Hz)."""
    f = _check_freqs(f_hz)
    g = np.asarray(psd, dtype=float)
    if f.ndim != 1 or g.shape != f.shape:
        raise ValueError("f_hz and psd must be 1-D arrays of equal length")
    if f.size > 1 and np.any(np.diff(f) <= 0):
        raise ValueError("f_hz must be strictly increasing")
    w2 = np.abs(frequency_response(name, f)) ** 2
    return float(np.sqrt(np.trapezoid(w2 * g, f)))
