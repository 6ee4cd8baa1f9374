r"""Terrain (road-input) model for the skidder ride model.

Two parallel, undeformable, random terrain tracks (left and right) excite
the four wheels of a two-axle vehicle.  The rear axle runs on the same two
tracks as the front axle, so it sees the front profile delayed by the
wheelbase.

Units and conventions
---------------------
* SI throughout: lengths in m, time in s, temporal frequency ``f`` in Hz,
  speed ``v`` in m/s (:func:`kmh_to_ms` converts from km/h).  Spatial
  frequency ``n`` is in cycles/m (not rad/m); ``n = f / v``.
* Wheel / channel order is always ``[FL, FR, RL, RR]`` = front-left,
  front-right, rear-left, rear-right (constants :data:`FL`, :data:`FR`,
  :data:`RL`, :data:`RR`, :data:`WHEELS`).
* All spectra are **one-sided**: the variance is ``integral_0^inf S df``
  (temporal, m^2/Hz) or ``integral_0^inf G dn`` (spatial, m^2/(cycles/m)
  = m^3).
* Cross spectra follow the convention of :func:`scipy.signal.csd`:
  ``S_xy(f) = (one-sided scaling) * E[conj(X(f)) Y(f)]``, so a Welch
  estimate ``scipy.signal.csd(x, y)`` converges to ``S[..., i, j]`` when
  ``x`` is channel ``i`` and ``y`` channel ``j``.  With this convention, if
  ``y(t) = x(t - tau)`` then ``S_xy = S_xx exp(-i 2 pi f tau)``.

Models
------
Spatial PSD of each track (power law, Chai, Rakheja & Shangguan)::

    G(n) = alpha * n**(-beta) * |H(n)|**2     for n_min <= n <= n_max
    G(n) = 0                                  otherwise

with ``alpha`` in m^2/(cycles/m)^(1-beta) (so G is in m^3) and ``beta``
dimensionless.  The band limits make the variance finite.

Tire model: the paper's tires are *point contacts*, so by default the profile
felt by a tire is the terrain itself (``contact_length = 0``, H = 1).  An
optional enveloping filter (off by default) makes the profile felt by a
tire the centred moving average of the true profile over the contact
length ``L``; its spatial frequency response is::

    H(n) = sinc(n L) = sin(pi n L) / (pi n L)     (numpy.sinc)

Its first zero lies at n = 1/L, i.e. f = v / L at speed v; the analytic spectra
and the synthesis refuse a filter whose first zero lies below
:data:`ENVELOPING_MIN_ZERO_HZ` (5 Hz) at the speed in use
(:func:`check_enveloping`), since such a filter removes the band of the
vehicle's bounce and pitch modes.  The same H is used in the analytic spectra
and in the synthesis.

Left/right coherence.  The two tracks have the same PSD and a real, smooth
coherency (normalised real cross-spectrum)::

    gamma(n) = 1 / (1 + (n / n_c)**p)

with exponent ``p`` (``coherence_exponent``, default 2), which is ~1 at low
n, exactly 0.5 at the cut-off ``n_c`` and -> 0 as ``(n_c/n)**p`` above it.  The left/right cross-PSD is ``gamma(n) G(n)``
(real: no phase between the tracks).  (The magnitude-squared coherence
``gamma**2`` used by :func:`scipy.signal.coherence` is 0.25 at ``n_c``.)
Coherence is a property of the terrain, so ``n_c`` is a spatial frequency
and the temporal cut-off scales with speed, ``f_c = v n_c``.  The default
``n_c = 0.72`` cycles/m puts the cut-off at 1 Hz at 5 km/h (3 Hz at
15 km/h).

Temporal spectra at forward speed ``v`` (m/s)::

    S(f) = G(f / v) / v                      (m^2/Hz, one-sided)
    tau  = wheelbase / v                     (rear(t) = front(t - tau))
    D(f) = exp(-i 2 pi f tau)

The 4x4 cross-spectral density matrix of the elevations
``z = [FL, FR, RL, RR]`` is (block form, axle x side)::

    S_zz(f) = S(f) * kron([[1, D], [conj(D), 1]], [[1, g], [g, 1]]),
    g = gamma(f / v)

which is Hermitian and positive semi-definite.  For the velocities
``zdot`` multiply by ``omega**2 = (2 pi f)**2`` (:func:`input_velocity_csd`);
the displacement/velocity cross-spectrum ``E[conj(z_i) zdot_j]`` is
``i omega S_zz[i, j]``.

Synthesis (:func:`synthesize`)
------------------------------
Gaussian spectral synthesis on a periodic record of ``N`` samples
(period ``P = N dt``), with Fourier lines ``f_k = k / P``.  For each line
three independent unit circular complex Gaussians ``C, E_L, E_R`` are
drawn and::

    X_FL = A_k (sqrt(g) C + sqrt(1 - g) E_L)
    X_FR = A_k (sqrt(g) C + sqrt(1 - g) E_R)
    X_RL = X_FL D(f_k),   X_RR = X_FR D(f_k)
    A_k  = N sqrt(S0(f_k) df / 2) H(f_k / v),   df = 1 / P

(``S0`` is ``S`` without the enveloping factor; using the signed ``H``
makes the record exactly the moving average of the un-enveloped record
drawn from the same generator state), so that each line carries variance
``S(f_k) df`` and the left/right coherency is exactly ``g``.
``z = irfft(X)`` and ``zdot = irfft(i 2 pi f X)`` (exact spectral
derivative, no finite differences).  The delay is applied as a phase
factor, hence exact also for non-integer sample delays.  Only the lines
inside the band ``[v n_min, v n_max]`` are drawn, in a fixed order
(``rng.standard_normal((3, n_band, 2))``: component [C, E_L, E_R], line,
[re, im]); the DC and Nyquist lines are zero; content above the Nyquist
frequency ``1/(2 dt)`` is not synthesised (no aliasing: the band is simply
truncated).  A 1 h record at dt = 1 ms takes ~1-2 s.

The record is periodic with period ``P``; ``N`` is the FFT-friendly length
(:func:`scipy.fft.next_fast_len`) of at least ``T + ceil(tau/dt)`` samples,
so the rear wheels over ``[0, duration]`` see front-track samples from
``[-tau, duration]`` without wrap-around onto the returned window, and at
least ``4 / (v n_min dt)`` samples (capped at 2**22) so that short records
still contain several Fourier lines in the lowest octave of the band.  The
returned window is the first ``T = round(duration / dt) + 1`` samples,
``t = arange(T) * dt``.  Finally, the sample mean of each channel over the
returned window is removed (zero-mean elevations); consequently
``rear(t) = front(t - tau)`` holds up to a constant offset per channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.fft

__all__ = [
    "FL", "FR", "RL", "RR", "WHEELS", "SPEED_MIN_MS", "SPEED_MAX_MS", "DEFAULT_COHERENCE_CUTOFF_N",
    "ENVELOPING_MIN_ZERO_HZ", "check_enveloping",
    "TerrainSpec", "TerrainRecord", "BAND_N", "kmh_to_ms", "ms_to_kmh",
    "enveloping_response", "coherency", "spatial_psd", "temporal_psd", "temporal_coherency",
    "input_csd", "input_velocity_csd", "synthesize",
]

FL, FR, RL, RR = 0, 1, 2, 3
WHEELS = ("FL", "FR", "RL", "RR")

SPEED_MIN_KMH = 1.0
SPEED_MAX_KMH = 30.0


def kmh_to_ms(speed_kmh: float) -> float:
    """Convert a speed from km/h to m/s."""
    return speed_kmh / 3.6


def ms_to_kmh(speed_ms: float) -> float:
    """Convert a speed from m/s to km/h."""
    return speed_ms * 3.6


SPEED_MIN_MS = kmh_to_ms(SPEED_MIN_KMH)  # 0.2778 m/s
SPEED_MAX_MS = kmh_to_ms(SPEED_MAX_KMH)  # 8.333 m/s

#: 1 Hz temporal cut-off at 5 km/h, expressed as a spatial frequency.
DEFAULT_COHERENCE_CUTOFF_N = 1.0 / kmh_to_ms(5.0)  # 0.72 cycles/m
#: lowest admissible temporal frequency (Hz) of the first zero v / L of the enveloping filter
ENVELOPING_MIN_ZERO_HZ = 5.0

#: band (cycles/m) of the terrain of a parameter set (:meth:`TerrainSpec.of`)
BAND_N = (0.05, 50.0)

# Automatic padding of short records (see module docstring).
_LOW_BAND_LINES = 4.0
_LOW_BAND_PAD_CAP = 2**22


def _finite_positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class TerrainSpec:
    """Statistical description of the two-track terrain.

    Attributes
    ----------
    alpha : float
        PSD level, m^2/(cycles/m)^(1-beta) (G in m^3).  Default 1e-4 is a
        placeholder; override it from the project's parameter file.
    beta : float
        PSD exponent (waviness), dimensionless, 0 < beta < 5.  Default 2.0 is
        a placeholder; override it from the project's parameter file.
    coherence_cutoff_n : float
        Spatial frequency (cycles/m) at which the left/right coherency
        gamma = 0.5.  Default 0.72 cycles/m = 1 Hz at 5 km/h; being a terrain
        property, the temporal cut-off is ``speed * coherence_cutoff_n``.
    n_min, n_max : float
        Band (cycles/m) of the roughness; G = 0 outside.  Defaults 0.01
        (100 m wavelength) and 50 (2 cm wavelength).
    contact_length : float
        Tire contact length (m) of the optional enveloping moving-average
        filter, H(n) = sinc(n * contact_length).  0.0 (default): point-contact
        tires (no filter).  Its first zero ``speed / contact_length`` must lie
        at or above 5 Hz at the speed in use (:func:`check_enveloping`).
    coherence_exponent : float
        Exponent p of the coherency gamma(n) = 1 / (1 + (n / n_c)^p),
        0.5 <= p <= 8 (default 2).
    """

    alpha: float = 1.0e-4
    beta: float = 2.0
    coherence_cutoff_n: float = DEFAULT_COHERENCE_CUTOFF_N
    n_min: float = 0.01
    n_max: float = 50.0
    contact_length: float = 0.0
    coherence_exponent: float = 2.0

    def __post_init__(self) -> None:
        alpha = _finite_positive("alpha", self.alpha)
        beta = _finite_positive("beta", self.beta)
        if not beta < 5.0:
            raise ValueError(f"beta must be in (0, 5), got {self.beta!r}")
        nc = _finite_positive("coherence_cutoff_n", self.coherence_cutoff_n)
        n_min = _finite_positive("n_min", self.n_min)
        n_max = _finite_positive("n_max", self.n_max)
        if not n_min < n_max:
            raise ValueError(
                f"n_min must be < n_max, got n_min={self.n_min!r}, n_max={self.n_max!r}"
            )
        try:
            lc = float(self.contact_length)
        except (TypeError, ValueError):
            raise ValueError(
                f"contact_length must be a real number, got {self.contact_length!r}"
            ) from None
        if not math.isfinite(lc) or lc < 0.0:
            raise ValueError(
                f"contact_length must be finite and >= 0, got {self.contact_length!r}"
            )
        p_coh = _finite_positive("coherence_exponent", self.coherence_exponent)
        if not 0.5 <= p_coh <= 8.0:
            raise ValueError(f"coherence_exponent must be in [0.5, 8], got {self.coherence_exponent!r}")
        for name, value in (
            ("coherence_exponent", p_coh),
            ("alpha", alpha),
            ("beta", beta),
            ("coherence_cutoff_n", nc),
            ("n_min", n_min),
            ("n_max", n_max),
            ("contact_length", lc),
        ):
            object.__setattr__(self, name, value)


    @classmethod
    def of(cls, p, roughness: float = 1.0) -> "TerrainSpec":
        """The terrain of a parameter set (:class:`torsioride_env.params.VehicleParams`: its
        ``terrain_alpha``, ``terrain_beta``, ``terrain_coherence_cutoff_n``,
        ``terrain_contact_length``, ``terrain_coherence_exponent``) in the band :data:`BAND_N`,
        the PSD level alpha multiplied by ``roughness``."""
        return cls(alpha=float(p.terrain_alpha) * roughness, beta=p.terrain_beta,
                   coherence_cutoff_n=p.terrain_coherence_cutoff_n, contact_length=p.terrain_contact_length,
                   coherence_exponent=p.terrain_coherence_exponent, n_min=BAND_N[0], n_max=BAND_N[1])


@dataclass(frozen=True, eq=False)
class TerrainRecord:
    """A synthesised four-wheel terrain input (arrays are read-only).

    Attributes
    ----------
    t : ndarray (T,)
        Time, s; ``t = arange(T) * dt``, ``T = round(duration / dt) + 1``.
    z : ndarray (T, 4)
        Elevations (m) under [FL, FR, RL, RR], zero sample mean per channel.
    zdot : ndarray (T, 4)
        Exact time derivatives of ``z`` (m/s).
    spec : TerrainSpec
    speed : float
        Forward speed, m/s.
    duration, dt : float
        Requested duration and time step, s.
    wheelbase : float
        m.
    delay : float
        Rear-axle delay ``tau = wheelbase / speed``, s.
    period : float
        Period ``N * dt`` (s) of the underlying periodic record.
    """

    t: np.ndarray
    z: np.ndarray
    zdot: np.ndarray
    spec: TerrainSpec
    speed: float
    duration: float
    dt: float
    wheelbase: float
    delay: float
    period: float


# ---------------------------------------------------------------------------
# Analytic spectra
# ---------------------------------------------------------------------------


def _as_freq(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    if np.any(a < 0.0):
        raise ValueError(f"{name} must be >= 0 (one-sided spectra)")
    return a


def _check_speed(speed) -> float:
    try:
        v = float(speed)
    except (TypeError, ValueError):
        raise ValueError(f"speed must be a real number (m/s), got {speed!r}") from None
    eps = 1e-9
    if not math.isfinite(v) or not (
        SPEED_MIN_MS * (1 - eps) <= v <= SPEED_MAX_MS * (1 + eps)
    ):
        raise ValueError(
            f"speed must be in [{SPEED_MIN_MS:.4f}, {SPEED_MAX_MS:.4f}] m/s "
            f"({SPEED_MIN_KMH:g}-{SPEED_MAX_KMH:g} km/h), got {speed!r} m/s"
        )
    return v


def _check_wheelbase(wheelbase) -> float:
    try:
        wb = float(wheelbase)
    except (TypeError, ValueError):
        raise ValueError(
            f"wheelbase must be a real number (m), got {wheelbase!r}"
        ) from None
    if not math.isfinite(wb) or wb < 0.0:
        raise ValueError(f"wheelbase must be finite and >= 0, got {wheelbase!r}")
    return wb


def enveloping_response(spec: TerrainSpec, n) -> np.ndarray:
    """Spatial response H(n) = sinc(n * contact_length) of the tire filter."""
    n = _as_freq(n, "n")
    return np.sinc(n * spec.contact_length)


def check_enveloping(spec: TerrainSpec, speed: float) -> None:
    """Raise ValueError if the enveloping filter has a zero below 5 Hz at ``speed`` (m/s)."""
    if spec.contact_length > 0.0 and speed / spec.contact_length < ENVELOPING_MIN_ZERO_HZ:
        raise ValueError(
            f"enveloping filter: contact_length {spec.contact_length:g} m puts its first zero at "
            f"{speed / spec.contact_length:.2f} Hz at {speed:g} m/s, below {ENVELOPING_MIN_ZERO_HZ:g} Hz; "
            f"use contact_length <= {speed / ENVELOPING_MIN_ZERO_HZ:.3g} m or 0 (point contact)")


def coherency(spec: TerrainSpec, n) -> np.ndarray:
    """Left/right coherency gamma(n) = 1 / (1 + (n / n_c)^p), in [0, 1]."""
    n = _as_freq(n, "n")
    return 1.0 / (1.0 + (n / spec.coherence_cutoff_n) ** spec.coherence_exponent)


def spatial_psd(spec: TerrainSpec, n) -> np.ndarray:
    """One-sided spatial PSD G(n) of one track, m^3 (m^2 per cycle/m).

    ``alpha n^-beta |H(n)|^2`` inside ``[n_min, n_max]``, 0 outside.
    """
    n = _as_freq(n, "n")
    inband = (n >= spec.n_min) & (n <= spec.n_max)
    g = np.zeros(n.shape, dtype=float)
    nb = n[inband]
    g[inband] = spec.alpha * nb ** (-spec.beta) * np.sinc(nb * spec.contact_length) ** 2
    return g


def temporal_psd(spec: TerrainSpec, f_hz, speed: float) -> np.ndarray:
    """One-sided temporal PSD S(f) = G(f/v)/v of one track, m^2/Hz."""
    v = _check_speed(speed)
    f = _as_freq(f_hz, "f_hz")
    return spatial_psd(spec, f / v) / v


def temporal_coherency(spec: TerrainSpec, f_hz, speed: float) -> np.ndarray:
    """Left/right coherency at temporal frequency f: gamma(f / v)."""
    v = _check_speed(speed)
    f = _as_freq(f_hz, "f_hz")
    return coherency(spec, f / v)


def input_csd(spec: TerrainSpec, f_hz, speed: float, wheelbase: float) -> np.ndarray:
    """4x4 one-sided CSD matrix of the elevations [FL, FR, RL, RR].

    Returns a complex array of shape ``f_hz.shape + (4, 4)`` with
    ``out[..., i, j] = E[conj(Z_i) Z_j]`` (scipy.signal.csd convention),
    Hermitian and positive semi-definite at every frequency.  The rear axle
    is the front delayed by ``tau = wheelbase / speed``.
    """
    v = _check_speed(speed)
    wb = _check_wheelbase(wheelbase)
    check_enveloping(spec, v)
    f = _as_freq(f_hz, "f_hz")
    s = spatial_psd(spec, f / v) / v
    g = coherency(spec, f / v)
    d = np.exp(-2j * np.pi * f * (wb / v))
    side = np.empty(f.shape + (2, 2), dtype=float)
    side[..., 0, 0] = side[..., 1, 1] = 1.0
    side[..., 0, 1] = side[..., 1, 0] = g
    axle = np.empty(f.shape + (2, 2), dtype=complex)
    axle[..., 0, 0] = axle[..., 1, 1] = 1.0
    axle[..., 0, 1] = d
    axle[..., 1, 0] = np.conj(d)
    # kron over the trailing two axes: index = 2 * axle + side
    out = axle[..., :, None, :, None] * side[..., None, :, None, :]
    out = out.reshape(f.shape + (4, 4))
    return out * s[..., None, None]


def input_velocity_csd(
    spec: TerrainSpec, f_hz, speed: float, wheelbase: float
) -> np.ndarray:
    """4x4 one-sided CSD matrix of the elevation rates zdot: (2 pi f)^2 S_zz."""
    f = _as_freq(f_hz, "f_hz")
    w2 = (2.0 * np.pi * f) ** 2
    return input_csd(spec, f, speed, wheelbase) * w2[..., None, None]


# ---------------------------------------------------------------------------
# Synthesis
# ---------------------------------------------------------------------------


def _record_length(n_out: int, tau: float, dt: float, v: float, n_min: float) -> int:
    n_delay = int(math.ceil(tau / dt - 1e-9)) if tau > 0 else 0
    n_need = n_out + n_delay
    n_low = min(int(math.ceil(_LOW_BAND_LINES / (v * n_min * dt))), _LOW_BAND_PAD_CAP)
    return int(scipy.fft.next_fast_len(max(n_need, n_low, 2), real=True))


@lru_cache(maxsize=32)
def _synthesis_plan(spec: TerrainSpec, v: float, n_rec: int, dt: float, tau: float):
    """The draw-independent part of :func:`synthesize` for one record layout (a pure function,
    cached: every reset of an environment uses the same layout): the band of FFT lines that carry
    power (a slice), the amplitudes of the common (coherent) and the independent part of each
    line, the rear-axle delay factors and the derivative factors; None for an empty band.
    Read-only arrays."""
    check_enveloping(spec, v)
    period = n_rec * dt
    n_lines = n_rec // 2 + 1
    df = 1.0 / period
    # Only the lines inside the (Nyquist-truncated) band carry power; the
    # DC line and, for even n_rec, the Nyquist line are always zero.
    k_hi_max = n_lines - 1 if n_rec % 2 else n_lines - 2
    k_lo = max(1, int(math.ceil(spec.n_min * v * period - 1e-9)))
    k_hi = min(k_hi_max, int(math.floor(spec.n_max * v * period + 1e-9)))
    if k_hi < k_lo:
        return None
    fb = np.arange(k_lo, k_hi + 1) * df
    nb = fb / v
    # un-enveloped power law inside the band, then the *signed* enveloping
    # response, so that the record is literally the moving average of
    # the un-enveloped one (same draws)
    s_raw = spec.alpha * nb ** (-spec.beta) / v
    s_raw[(nb < spec.n_min) | (nb > spec.n_max)] = 0.0
    g = coherency(spec, nb)
    amp = n_rec * np.sqrt(s_raw * (df / 2.0)) * np.sinc(nb * spec.contact_length)
    out = (amp * np.sqrt(g), amp * np.sqrt(1.0 - g), np.exp(-2j * np.pi * tau * fb), 2j * np.pi * fb)
    for arr in out:
        arr.flags.writeable = False
    return (slice(k_lo, k_hi + 1), *out)


def _check_synthesis_args(spec, speed, duration, dt, wheelbase, rng):
    if not isinstance(spec, TerrainSpec):
        raise ValueError(f"spec must be a TerrainSpec, got {type(spec).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    v = _check_speed(speed)
    wb = _check_wheelbase(wheelbase)
    duration = _finite_positive("duration", duration)
    dt = _finite_positive("dt", dt)
    if dt > duration:
        raise ValueError(f"dt ({dt!r}) must not exceed duration ({duration!r})")
    return v, wb, duration, dt


def synthesize(
    spec: TerrainSpec,
    speed: float,
    duration: float,
    dt: float,
    wheelbase: float,
    rng: np.random.Generator,
) -> TerrainRecord:
    """Synthesise a Gaussian four-wheel terrain input record.

    Parameters
    ----------
    spec : TerrainSpec
    speed : float
        Forward speed, m/s (1-30 km/h).
    duration : float
        Record duration, s; ``T = round(duration / dt) + 1`` samples are
        returned at ``t = arange(T) * dt``.
    dt : float
        Time step, s.
    wheelbase : float
        Front-to-rear axle distance, m (>= 0).
    rng : numpy.random.Generator
        Sole source of randomness; same state -> identical record.

    See the module docstring for the method (periodic FFT synthesis,
    exact phase-factor delay, spectral derivative, mean removal).
    """
    v, wb, duration, dt = _check_synthesis_args(spec, speed, duration, dt, wheelbase, rng)
    n_out = int(round(duration / dt)) + 1
    tau = wb / v
    n_rec = _record_length(n_out, tau, dt, v, spec.n_min)
    period = n_rec * dt

    plan = _synthesis_plan(spec, v, n_rec, dt, tau)
    x = np.zeros((4, n_rec // 2 + 1), dtype=complex)
    if plan is not None:
        band, a_c, a_e, delay, deriv = plan
        # Fixed draw layout: (component [C, E_L, E_R], line, [re, im]);
        # unit circular complex Gaussians, E|.|^2 = 1.
        w = rng.standard_normal((3, a_c.size, 2))
        w *= math.sqrt(0.5)
        w = w.view(complex)[..., 0]
        common = a_c * w[0]
        x[FL, band] = common + a_e * w[1]
        x[FR, band] = common + a_e * w[2]
        del w, common
        x[RL, band] = x[FL, band] * delay
        x[RR, band] = x[FR, band] * delay
    else:  # band entirely above Nyquist or below 1/period: flat record
        band, deriv = slice(0, 0), np.zeros(0, dtype=complex)

    z = scipy.fft.irfft(x, n=n_rec, axis=-1)[:, :n_out]
    x[:, band] *= deriv
    zdot = scipy.fft.irfft(x, n=n_rec, axis=-1)[:, :n_out]
    del x

    z = z - z.mean(axis=1, keepdims=True)
    z = np.ascontiguousarray(z.T)
    zdot = np.ascontiguousarray(zdot.T)
    t = np.arange(n_out) * dt
    for arr in (t, z, zdot):
        arr.flags.writeable = False
    return TerrainRecord(
        t=t,
        z=z,
        zdot=zdot,
        spec=spec,
        speed=v,
        duration=duration,
        dt=dt,
        wheelbase=wb,
        delay=tau,
        period=period,
    )
