"""Tests for torsioride_env.terrain.

Statistical checks use Welch estimates of 4 h records sampled at 100 Hz
(nperseg = 100 s, 50 % overlap), band-averaged over octave bands between
0.1 and 20 Hz.  With this record length the relative standard deviation
of a band-averaged PSD is <= ~2.6 % (lowest octave, which also carries a
~+1.5 % Welch leakage bias for the steep n^-2 spectrum); over 25 seeds x 2
speeds the worst band deviation measured was 7.5 %.  The tolerance below
(12 %) is therefore > 4 sigma, yet a 30 % error in alpha or a 0.3 error in
beta (even pivoted about the band centre) is rejected, see
``test_psd_check_is_sensitive``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from torsioride_env import terrain as tr
from torsioride_env.terrain import (
    FL,
    FR,
    RL,
    RR,
    TerrainRecord,
    TerrainSpec,
    coherency,
    input_csd,
    input_velocity_csd,
    kmh_to_ms,
    spatial_psd,
    synthesize,
    temporal_coherency,
    temporal_psd,
)
from torsioride_env.terrain_stream import TerrainStream

WHEELBASE = 3.0
FS = 100.0
DT = 1.0 / FS
DURATION = 4 * 3600.0
NPERSEG = 10_000
EDGES = [0.1, 0.2, 0.4, 0.8, 1.6, 3.2, 6.4, 12.8, 20.0]  # octave bands, Hz

PSD_RTOL = 0.12
COH_ATOL = 0.05
PHASE_ATOL = 0.05  # rad


def _bands(f):
    return [(lo, hi, (f >= lo) & (f < hi)) for lo, hi in zip(EDGES[:-1], EDGES[1:])]


def _psd_band_deviation(f, pxx, target):
    """Max over octave bands of |mean(pxx)/mean(target) - 1|."""
    return max(abs(pxx[m].mean() / target[m].mean() - 1.0) for _, _, m in _bands(f))


@pytest.fixture(scope="module", params=[(5.0, 11), (15.0, 12)], ids=["5kmh", "15kmh"])
def welch_case(request):
    kmh, seed = request.param
    spec = TerrainSpec()
    v = kmh_to_ms(kmh)
    rec = synthesize(spec, v, DURATION, DT, WHEELBASE, np.random.default_rng(seed))
    f, pxx = signal.welch(rec.z.T, fs=FS, nperseg=NPERSEG)
    _, c_lr = signal.csd(rec.z[:, FL], rec.z[:, FR], fs=FS, nperseg=NPERSEG)
    _, c_fr = signal.csd(rec.z[:, FL], rec.z[:, RL], fs=FS, nperseg=NPERSEG)
    _, c_fr2 = signal.csd(rec.z[:, FR], rec.z[:, RR], fs=FS, nperseg=NPERSEG)
    return dict(spec=spec, v=v, rec=rec, f=f, pxx=pxx, c_lr=c_lr, c_fr=(c_fr, c_fr2))


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(alpha=0.0),
        dict(alpha=-1e-4),
        dict(alpha=float("nan")),
        dict(beta=0.0),
        dict(beta=5.0),
        dict(beta=-1.0),
        dict(coherence_cutoff_n=0.0),
        dict(n_min=0.0),
        dict(n_min=2.0, n_max=1.0),
        dict(n_max=float("inf")),
        dict(contact_length=-0.1),
        dict(alpha="x"),
    ],
)
def test_spec_validation(kwargs):
    with pytest.raises(ValueError):
        TerrainSpec(**kwargs)


def test_spec_defaults():
    spec = TerrainSpec()
    assert spec.alpha > 0 and 0 < spec.beta < 5
    # 1 Hz cut-off at 5 km/h; 3 Hz at 15 km/h (spatial property)
    assert spec.coherence_cutoff_n * kmh_to_ms(5.0) == pytest.approx(1.0)
    assert spec.coherence_cutoff_n == pytest.approx(0.72)
    with pytest.raises(Exception):
        spec.alpha = 1.0  # frozen


@pytest.mark.parametrize("speed", [0.2, 8.5, 0.0, -1.0, float("nan")])
def test_speed_validation(speed):
    spec = TerrainSpec()
    with pytest.raises(ValueError):
        temporal_psd(spec, [1.0], speed)
    with pytest.raises(ValueError):
        input_csd(spec, [1.0], speed, WHEELBASE)
    with pytest.raises(ValueError):
        synthesize(spec, speed, 1.0, 0.01, WHEELBASE, np.random.default_rng(0))


def test_speed_range_endpoints_accepted():
    spec = TerrainSpec()
    for kmh in (1.0, 30.0):
        temporal_psd(spec, [1.0], kmh_to_ms(kmh))
    assert tr.SPEED_MIN_MS == pytest.approx(0.2778, abs=1e-4)
    assert tr.SPEED_MAX_MS == pytest.approx(8.333, abs=1e-3)


@pytest.mark.parametrize(
    "args",
    [
        dict(duration=0.0),
        dict(duration=-1.0),
        dict(dt=0.0),
        dict(dt=2.0, duration=1.0),
        dict(wheelbase=-1.0),
        dict(rng=np.random.RandomState(0)),
        dict(rng=0),
        dict(spec="not a spec"),
    ],
)
def test_synthesize_validation(args):
    kw = dict(
        spec=TerrainSpec(),
        speed=kmh_to_ms(5),
        duration=1.0,
        dt=0.01,
        wheelbase=WHEELBASE,
        rng=np.random.default_rng(0),
    )
    kw.update(args)
    with pytest.raises(ValueError):
        synthesize(**kw)


def test_negative_frequency_rejected():
    with pytest.raises(ValueError):
        spatial_psd(TerrainSpec(), [-1.0])


# ---------------------------------------------------------------------------
# Analytic spectra
# ---------------------------------------------------------------------------


def test_spatial_and_temporal_psd():
    spec = TerrainSpec(alpha=2e-4, beta=2.3, n_min=0.05, n_max=10.0)
    n = np.array([0.0, 0.01, 0.05, 0.5, 1.0, 10.0, 20.0])
    g = spatial_psd(spec, n)
    expected = np.where((n >= 0.05) & (n <= 10.0), 2e-4 * np.where(n > 0, n, 1) ** -2.3, 0.0)
    np.testing.assert_allclose(g, expected, rtol=1e-12)
    v = kmh_to_ms(10.0)
    f = np.linspace(0.0, 30.0, 301)
    np.testing.assert_allclose(temporal_psd(spec, f, v), spatial_psd(spec, f / v) / v)
    # variance is speed independent
    fine = np.linspace(0, 40, 400_001)
    var = [np.trapezoid(temporal_psd(spec, fine * s, s) * s, fine) for s in (1.0, 3.0)]
    assert var[0] == pytest.approx(var[1], rel=1e-3)


def test_enveloping_filter_in_psd():
    spec0 = TerrainSpec()
    spec1 = TerrainSpec(contact_length=0.5)
    n = np.array([0.1, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(
        spatial_psd(spec1, n), spatial_psd(spec0, n) * np.sinc(n * 0.5) ** 2, atol=1e-300
    )
    assert spatial_psd(spec1, [2.0])[0] == pytest.approx(0.0, abs=1e-20)


def test_point_contact_default_and_enveloping_zero_guard():
    # default: point-contact tires, the PSD is the bare power law
    spec = TerrainSpec()
    n = np.array([0.5, 1.0, 4.0])
    np.testing.assert_allclose(spatial_psd(spec, n), spec.alpha * n ** (-spec.beta))
    v = kmh_to_ms(5.0)
    f = np.array([1.0, 2.0])
    # a contact length whose first zero v / L lies below 5 Hz at the speed in use is refused
    bad = TerrainSpec(contact_length=0.58)  # zero at 2.4 Hz at 5 km/h
    with pytest.raises(ValueError, match="below 5 Hz"):
        input_csd(bad, f, v, WHEELBASE)
    with pytest.raises(ValueError, match="below 5 Hz"):
        synthesize(bad, v, 2.0, 1e-3, WHEELBASE, np.random.default_rng(0))
    # ... but accepted at a speed that moves the zero above 5 Hz (0.58 m at 15 km/h: 7.2 Hz)
    input_csd(bad, f, kmh_to_ms(15.0), WHEELBASE)
    with pytest.raises(ValueError, match="coherence_exponent"):
        TerrainSpec(coherence_exponent=0.1)


@pytest.mark.parametrize("p", [1.0, 2.0, 3.5])
def test_coherency_exponent(p):
    spec = TerrainSpec(coherence_exponent=p)
    nc = spec.coherence_cutoff_n
    assert coherency(spec, [nc])[0] == pytest.approx(0.5)
    # high-frequency asymptote (n_c / n)^p
    n = 1e4 * nc
    assert coherency(spec, [n])[0] == pytest.approx((nc / n) ** p, rel=1e-3)
    m = input_csd(spec, np.array([2.0 * kmh_to_ms(5.0) * nc]), kmh_to_ms(5.0), WHEELBASE)[0]
    assert np.real(m[0, 1] / m[0, 0]) == pytest.approx(1 / (1 + 2.0**p))


def test_coherency_model():
    spec = TerrainSpec()
    nc = spec.coherence_cutoff_n
    assert coherency(spec, [nc])[0] == pytest.approx(0.5)
    assert coherency(spec, [0.0])[0] == 1.0
    n = np.logspace(-3, 3, 200)
    g = coherency(spec, n)
    assert np.all((g >= 0) & (g <= 1)) and np.all(np.diff(g) < 0)
    assert g[-1] < 1e-6
    # temporal cut-off scales with speed
    for kmh in (5.0, 15.0):
        v = kmh_to_ms(kmh)
        assert temporal_coherency(spec, [v * nc], v)[0] == pytest.approx(0.5)
    assert kmh_to_ms(5.0) * nc == pytest.approx(1.0)


def test_input_csd_structure():
    spec = TerrainSpec(contact_length=0.25, coherence_exponent=3.0)
    v = kmh_to_ms(5.0)
    f = np.linspace(0.0, 60.0, 1201)
    m = input_csd(spec, f, v, WHEELBASE)
    assert m.shape == (f.size, 4, 4) and np.iscomplexobj(m)
    np.testing.assert_array_equal(m, np.conj(np.swapaxes(m, -1, -2)))
    s = temporal_psd(spec, f, v)
    g = temporal_coherency(spec, f, v)
    d = np.exp(-2j * np.pi * f * WHEELBASE / v)
    for i in range(4):
        np.testing.assert_allclose(m[:, i, i].real, s, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m[:, FL, FR], g * s, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m[:, RL, RR], g * s, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m[:, FL, RL], s * d, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m[:, FR, RR], s * d, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m[:, FL, RR], g * s * d, rtol=1e-12, atol=0)
    np.testing.assert_allclose(m[:, FR, RL], g * s * d, rtol=1e-12, atol=0)
    eig = np.linalg.eigvalsh(m)
    assert np.all(eig >= -1e-12 * np.maximum(s, 1e-300)[:, None])
    mv = input_velocity_csd(spec, f, v, WHEELBASE)
    np.testing.assert_allclose(mv, m * ((2 * np.pi * f) ** 2)[:, None, None])
    # scalar frequency
    assert input_csd(spec, 1.0, v, WHEELBASE).shape == (4, 4)


# ---------------------------------------------------------------------------
# Synthesis: basic properties
# ---------------------------------------------------------------------------


def test_record_shape_and_metadata():
    spec = TerrainSpec()
    v = kmh_to_ms(5.0)
    rec = synthesize(spec, v, 10.0, 0.01, WHEELBASE, np.random.default_rng(1))
    assert isinstance(rec, TerrainRecord)
    assert rec.t.shape == (1001,) and rec.z.shape == (1001, 4) and rec.zdot.shape == (1001, 4)
    np.testing.assert_allclose(rec.t, np.arange(1001) * 0.01)
    assert rec.delay == pytest.approx(WHEELBASE / v)
    assert rec.period >= 10.0 + rec.delay
    assert rec.spec is spec and rec.speed == v and rec.wheelbase == WHEELBASE
    np.testing.assert_allclose(rec.z.mean(axis=0), 0.0, atol=1e-15)
    assert np.all(np.isfinite(rec.z)) and np.all(np.isfinite(rec.zdot))
    assert rec.z.std() > 0
    with pytest.raises(ValueError):
        rec.z[0, 0] = 1.0  # read-only


@pytest.mark.parametrize("duration,dt", [(1.0, 0.01), (0.95, 0.001), (7.3, 0.0137)])
def test_any_length(duration, dt):
    rec = synthesize(TerrainSpec(), 2.0, duration, dt, 2.5, np.random.default_rng(3))
    assert rec.z.shape == (int(round(duration / dt)) + 1, 4)


def test_reproducibility():
    spec = TerrainSpec()
    args = (spec, kmh_to_ms(7.0), 20.0, 0.005, WHEELBASE)
    a = synthesize(*args, np.random.default_rng(42))
    b = synthesize(*args, np.random.default_rng(42))
    c = synthesize(*args, np.random.default_rng(43))
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.zdot, b.zdot)
    assert not np.allclose(a.z, c.z)
    # consumes the generator (successive draws differ)
    rng = np.random.default_rng(42)
    d1 = synthesize(*args, rng)
    d2 = synthesize(*args, rng)
    np.testing.assert_array_equal(d1.z, a.z)
    assert not np.allclose(d1.z, d2.z)


def test_integer_sample_delay_is_exact():
    v = kmh_to_ms(5.0)
    dt = 0.01
    m = 216
    wb = m * dt * v  # tau = 2.16 s = 216 samples
    rec = synthesize(TerrainSpec(), v, 30.0, dt, wb, np.random.default_rng(5))
    for front, rear in ((FL, RL), (FR, RR)):
        diff = rec.z[m:, rear] - rec.z[:-m, front]
        np.testing.assert_allclose(diff, diff[0], atol=1e-12 * rec.z.std())
        np.testing.assert_allclose(
            rec.zdot[m:, rear], rec.zdot[:-m, front], atol=1e-10 * rec.zdot.std()
        )


def test_zdot_matches_gradient():
    # band-limited so that all content is far below Nyquist (f_max ~ 7 Hz)
    spec = TerrainSpec(n_max=5.0)
    dt = 1e-3
    rec = synthesize(spec, kmh_to_ms(5.0), 60.0, dt, WHEELBASE, np.random.default_rng(8))
    grad = np.gradient(rec.z, dt, axis=0)[1:-1]
    zd = rec.zdot[1:-1]
    err = np.sqrt(np.mean((grad - zd) ** 2, axis=0)) / np.sqrt(np.mean(zd**2, axis=0))
    assert np.all(err < 1e-3), err


def test_zdot_matches_gradient_low_frequency_default_spec():
    spec = TerrainSpec()
    v = kmh_to_ms(5.0)
    dt = 1e-3
    rec = synthesize(spec, v, 200.0, dt, WHEELBASE, np.random.default_rng(9))
    grad = np.gradient(rec.z[:, FL], dt)
    sos = signal.butter(4, 5.0, fs=1 / dt, output="sos")
    a = signal.sosfiltfilt(sos, grad)[2000:-2000]
    b = signal.sosfiltfilt(sos, rec.zdot[:, FL])[2000:-2000]
    assert np.sqrt(np.mean((a - b) ** 2)) < 1e-3 * np.sqrt(np.mean(b**2))


def test_enveloping_is_moving_average():
    # same seed, same record length: the enveloped profile is the centred
    # moving average (over the contact length) of the un-enveloped one
    v = kmh_to_ms(5.0)
    dt = 1e-3
    m = 180  # samples in the averaging window -> L = v * m * dt = 0.25 m (first zero 5.6 Hz)
    length = v * m * dt
    base = TerrainSpec(n_max=10.0)
    env = TerrainSpec(n_max=10.0, contact_length=length)
    r0 = synthesize(base, v, 20.0, dt, WHEELBASE, np.random.default_rng(4))
    r1 = synthesize(env, v, 20.0, dt, WHEELBASE, np.random.default_rng(4))
    assert r0.period == r1.period
    w = np.ones(m + 1)
    w[0] = w[-1] = 0.5
    w /= m  # trapezoidal rule of the continuous average
    for ch in range(4):
        ma = np.convolve(r0.z[:, ch], w, mode="valid")
        ref = r1.z[m // 2 : -(m // 2), ch]
        ma = ma - ma.mean()
        ref = ref - ref.mean()
        assert np.sqrt(np.mean((ma - ref) ** 2)) < 2e-3 * ref.std()


# ---------------------------------------------------------------------------
# Synthesis: statistics against the target spectra (Welch)
# ---------------------------------------------------------------------------


def test_psd_matches_target(welch_case):
    c = welch_case
    target = temporal_psd(c["spec"], c["f"], c["v"])
    for ch in range(4):
        dev = _psd_band_deviation(c["f"], c["pxx"][ch], target)
        assert dev < PSD_RTOL, (tr.WHEELS[ch], dev)


def test_variance_matches_target():
    # total variance in the represented band (long record, many low lines)
    spec = TerrainSpec(n_min=0.1)
    v = kmh_to_ms(5.0)
    rec = synthesize(spec, v, 3600.0, 0.01, WHEELBASE, np.random.default_rng(21))
    f = np.arange(1, int(rec.period / (2 * rec.dt))) / rec.period
    var = np.sum(temporal_psd(spec, f, v)) / rec.period
    np.testing.assert_allclose(rec.z.var(axis=0), var, rtol=0.15)


def test_psd_check_is_sensitive(welch_case):
    c = welch_case
    spec, f, v = c["spec"], c["f"], c["v"]
    n_ref = np.sqrt(EDGES[0] * EDGES[-1]) / v  # band centre (log)
    wrong = [
        TerrainSpec(alpha=spec.alpha * 1.3, beta=spec.beta),
        TerrainSpec(alpha=spec.alpha / 1.3, beta=spec.beta),
        TerrainSpec(alpha=spec.alpha * n_ref**0.3, beta=spec.beta + 0.3),
        TerrainSpec(alpha=spec.alpha * n_ref**-0.3, beta=spec.beta - 0.3),
    ]
    for w in wrong:
        target = temporal_psd(w, f, v)
        assert _psd_band_deviation(f, c["pxx"][FL], target) > PSD_RTOL


def test_left_right_coherency(welch_case):
    c = welch_case
    f, pxx, c_lr = c["f"], c["pxx"], c["c_lr"]
    s = temporal_psd(c["spec"], f, c["v"])
    g = temporal_coherency(c["spec"], f, c["v"])
    for lo, hi, m in _bands(f):
        est = c_lr[m].real.mean() / np.sqrt(pxx[FL, m].mean() * pxx[FR, m].mean())
        expected = (g[m] * s[m]).mean() / s[m].mean()
        assert abs(est - expected) < COH_ATOL, (lo, hi, est, expected)
        # imaginary part ~ 0 (no phase between the tracks)
        quad = c_lr[m].imag.mean() / np.sqrt(pxx[FL, m].mean() * pxx[FR, m].mean())
        assert abs(quad) < COH_ATOL
    # the coherence really falls off around the cut-off
    fc = c["v"] * c["spec"].coherence_cutoff_n
    low = (f >= 0.1) & (f < fc / 4)
    high = (f > 8 * fc) & (f <= 20)
    est_low = c_lr[low].real.mean() / np.sqrt(pxx[FL, low].mean() * pxx[FR, low].mean())
    assert est_low > 0.9
    if high.any():
        est_high = c_lr[high].real.mean() / np.sqrt(pxx[FL, high].mean() * pxx[FR, high].mean())
        assert est_high < 0.1


def test_front_rear_phase_matches_delay(welch_case):
    c = welch_case
    f = c["f"]
    tau = c["rec"].delay
    m = (f >= EDGES[0]) & (f <= EDGES[-1])
    for cxy in c["c_fr"]:
        resid = np.angle(cxy[m] * np.exp(2j * np.pi * f[m] * tau))
        assert np.max(np.abs(resid)) < PHASE_ATOL
        # and the raw phase is indeed the delay (not zero) somewhere
        assert np.max(np.abs(np.angle(cxy[m]))) > 1.0


def test_front_rear_cross_correlation_peak(welch_case):
    rec = welch_case["rec"]
    n = 60_000  # 600 s is plenty
    x = rec.z[:n, FL] - rec.z[:n, FL].mean()
    y = rec.z[:n, RL] - rec.z[:n, RL].mean()
    nfft = 2 * n
    xc = np.fft.irfft(np.conj(np.fft.rfft(x, nfft)) * np.fft.rfft(y, nfft), nfft)
    lag = int(np.argmax(xc[: n // 2]))
    assert abs(lag * rec.dt - rec.delay) <= rec.dt


# ---------------------------------------------------------------------------
# Chunked synthesis (TerrainStream): statistics of a streamed record vs the target
# ---------------------------------------------------------------------------

STREAM_L, STREAM_O = 4000, 3000  # 40 s blocks, 30 s cross-fade at 100 Hz (the environment's)


def _stream(spec, v, seconds, seed, dt=DT, L=STREAM_L, O=STREAM_O):
    s = TerrainStream(spec, v, dt, WHEELBASE, np.random.default_rng(seed), L, O)
    zs, zds, blocks = [], [], []
    n = 0
    while n < seconds / dt:
        z, zd = s.next_block()
        blocks.append((z, zd))
        zs.append(z[:-1])
        zds.append(zd[:-1])
        n += len(z) - 1
    return np.concatenate(zs), np.concatenate(zds), blocks, s


@pytest.fixture(scope="module")
def stream_case():
    spec, v = TerrainSpec(), kmh_to_ms(5.0)
    z, zd, _, s = _stream(spec, v, 2 * 3600.0, 31)
    f, pxx = signal.welch(z.T, fs=FS, nperseg=NPERSEG)
    _, c_lr = signal.csd(z[:, FL], z[:, FR], fs=FS, nperseg=NPERSEG)
    _, c_fr = signal.csd(z[:, FL], z[:, RL], fs=FS, nperseg=NPERSEG)
    return dict(spec=spec, v=v, z=z, f=f, pxx=pxx, c_lr=c_lr, c_fr=c_fr, tau=s.tau_s * DT)


def test_stream_psd_matches_target(stream_case):
    c = stream_case
    target = temporal_psd(c["spec"], c["f"], c["v"])
    for ch in range(4):
        dev = _psd_band_deviation(c["f"], c["pxx"][ch], target)
        assert dev < PSD_RTOL, (tr.WHEELS[ch], dev)
    wrong = temporal_psd(TerrainSpec(alpha=c["spec"].alpha * 1.3), c["f"], c["v"])
    assert _psd_band_deviation(c["f"], c["pxx"][FL], wrong) > PSD_RTOL  # the check is sensitive


def test_stream_coherency_and_delay(stream_case):
    c = stream_case
    f, pxx = c["f"], c["pxx"]
    s = temporal_psd(c["spec"], f, c["v"])
    g = temporal_coherency(c["spec"], f, c["v"])
    for lo, hi, m in _bands(f):
        est = c["c_lr"][m].real.mean() / np.sqrt(pxx[FL, m].mean() * pxx[FR, m].mean())
        assert abs(est - (g[m] * s[m]).mean() / s[m].mean()) < COH_ATOL, (lo, hi)
    m = (f >= EDGES[0]) & (f <= EDGES[-1])
    resid = np.angle(c["c_fr"][m] * np.exp(2j * np.pi * f[m] * c["tau"]))
    assert np.max(np.abs(resid)) < PHASE_ATOL


def test_stream_is_seamless_and_reproducible():
    """Consecutive blocks share their boundary sample; zdot is the derivative of z across the
    cross-fades as well as inside the blocks (a smooth spec, so that the trapezoidal rule is
    accurate; without the cross-fade's theta' term the check fails); the variance in the
    cross-fades is that of the blocks; same seed, same stream."""
    spec, v = TerrainSpec(n_max=1.0), kmh_to_ms(5.0)
    z, zd, blocks, s = _stream(spec, v, 3600.0, 5)
    for (za, zda), (zb, zdb) in zip(blocks[:-1], blocks[1:]):
        np.testing.assert_array_equal(za[-1], zb[0])
        np.testing.assert_array_equal(zda[-1], zdb[0])
    err = np.abs(np.diff(z, axis=0) / DT - 0.5 * (zd[1:] + zd[:-1]))
    k = np.arange(len(err)) % STREAM_L
    fade = k < STREAM_O + int(np.ceil(s.tau_s))  # front and rear cross-fades
    scale = zd.std(axis=0)
    assert (err[~fade].max(axis=0) < 2e-3 * scale).all()
    assert (err[fade].max(axis=0) < 2e-3 * scale).all(), (err[fade].max(axis=0), scale)
    # the theta' term is what makes zdot the derivative in the cross-fades
    th_dot = np.pi / (STREAM_O * DT)  # its largest value
    assert th_dot * z.std(axis=0).min() > 10 * 2e-3 * scale.max()
    kz = np.arange(len(z)) % STREAM_L
    in_fade = (kz > 0) & (kz < STREAM_O)
    np.testing.assert_allclose(z[in_fade].var(axis=0), z[~in_fade].var(axis=0), rtol=0.25)  # 90 cross-fades
    z2, zd2, _, _ = _stream(spec, v, 200.0, 5)
    np.testing.assert_array_equal(z2, z[:len(z2)])
    np.testing.assert_array_equal(zd2, zd[:len(zd2)])
