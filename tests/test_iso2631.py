"""Tests for torsioride_env.iso2631."""

import numpy as np
import pytest
from scipy import signal

from torsioride_env import iso2631 as iso

# ---------------------------------------------------------------------------
# Reference tables: ISO 2631-1:1997 Table 3 (Wk, Wd, Wf) and Table 4 (Wc, We,
# Wj), weighting factors x 1000, typed in from a public transcription of the
# standard's tables: the Python class `ISO2631Analyzer` ("Exact frequency
# weightings from ISO 2631-1 Tables 3 and 4", public GitHub code found via the
# code-search index, file id 25104960787).  Wk, Wd and Wc 0.5-80 Hz are
# independently confirmed by a second public transcription (a C# rms
# calculator with arrays `wk`, `wd`, `wc`, code-search file id 42047033972),
# and Wk/Wd 0.1-80 Hz by a third (`overall_aw_value`, file id 18026302511).
#
# Frequency convention: the tables are reproduced by the Annex A formulas when
# they are evaluated at the NOMINAL band centre frequencies (0.1, 0.125, 0.16,
# ..., 80): max deviation 0.37 % (Wk 0.28 %, Wd 0.33 %, Wc 0.39 %, We 0.36 %,
# Wj 0.37 %, Wf 0.92 % -- the latter where the table keeps only 2 digits).
# At the exact centres 10^(n/10) the deviation reaches 1.8-1.9 % (e.g. at
# 0.16 vs 0.1585 Hz, where the weightings are steep), i.e. it does NOT meet
# the 1 % criterion; see test_exact_band_centres_do_not_match.
#
# Two table entries disagree with the Annex A formula and are skipped:
#   * Wd at 10 Hz: table 212, formula 201.7 (-4.9 %).  Both independent
#     transcriptions give 212, and the neighbours (253 at 8 Hz, 161 at
#     12.5 Hz) follow the formula to 0.1 %, so this looks like a misprint in
#     the standard's table itself, not in our model.
#   * Wj at 4 Hz: the transcription gives 528, formula 625.1 (+18 %); the
#     neighbours (524 at 3.15 Hz, 793 at 5 Hz) follow the formula to 0.1 %, so
#     this is most likely a typo of the transcription (only one source found).
# ---------------------------------------------------------------------------
NOMINAL_F = np.array([
    0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8,
    1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0,
    10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0,
])
EXACT_F = 10.0 ** (np.arange(-10, 20) / 10.0)

TABLE = {
    "Wk": [31.2, 48.6, 79.0, 121, 182, 263, 352, 418, 459, 477,
           482, 484, 494, 531, 631, 804, 967, 1039, 1054, 1036,
           988, 902, 768, 636, 513, 405, 314, 246, 186, 132],
    "Wd": [62.4, 97.3, 158, 243, 365, 530, 713, 853, 944, 992,
           1011, 1008, 968, 890, 776, 642, 512, 409, 323, 253,
           212, 161, 125, 100, 80.0, 63.2, 49.4, 38.8, 29.5, 21.1],
    "Wc": [62.4, 97.2, 158, 243, 364, 527, 708, 843, 929, 972,
           991, 1000, 1007, 1012, 1017, 1022, 1024, 1013, 974, 891,
           776, 647, 512, 409, 325, 256, 199, 156, 118, 84.4],
    "We": [62.5, 97.5, 159, 245, 368, 536, 723, 862, 939, 941,
           880, 772, 632, 512, 409, 323, 253, 202, 160, 125,
           100, 80.1, 62.5, 50.0, 39.9, 31.6, 24.7, 19.4, 14.8, 10.5],
    "Wj": [31.0, 48.3, 78.5, 120, 181, 262, 351, 417, 458, 478,
           484, 485, 483, 482, 489, 524, 528, 793, 946, 1017,
           1030, 1026, 1018, 1012, 1007, 1001, 991, 972, 931, 843],
}
SKIP = {"Wd": (10.0,), "Wj": (4.0,)}  # see comment above

WF_F = np.array([
    0.02, 0.025, 0.0315, 0.04, 0.05, 0.063, 0.08, 0.1, 0.125, 0.16,
    0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6,
    2.0, 2.5, 3.15, 4.0,
])
WF_TABLE = [24.2, 37.7, 59.7, 97.1, 157, 267, 461, 695, 895, 1006,
            992, 854, 619, 384, 224, 116, 53.0, 23.5, 9.98, 3.77,
            1.55, 0.64, 0.25, 0.097]


def _table_dev(name, freqs):
    ref = np.array(TABLE[name]) / 1000.0
    keep = ~np.isin(NOMINAL_F, SKIP.get(name, ()))
    mag = np.abs(iso.frequency_response(name, np.asarray(freqs)[keep]))
    return mag / ref[keep] - 1.0


@pytest.mark.parametrize("name", ["Wk", "Wd", "We", "Wc", "Wj"])
def test_table_values_nominal_centres(name):
    dev = _table_dev(name, NOMINAL_F)
    assert np.max(np.abs(dev)) < 0.01, dev


def test_table_values_wf():
    mag = np.abs(iso.frequency_response("Wf", WF_F))
    dev = mag / (np.array(WF_TABLE) / 1000.0) - 1.0
    assert np.max(np.abs(dev)) < 0.01, dev


def test_exact_band_centres_do_not_match():
    # Documents the frequency convention: exact centres 10^(n/10) miss 1 %.
    dev = _table_dev("Wk", EXACT_F)
    assert np.max(np.abs(dev)) > 0.01


def test_skipped_entries_really_disagree():
    # keep the skip list honest: if the model changed to fit them, revisit.
    assert abs(abs(iso.frequency_response("Wd", 10.0)) - 0.212) > 0.005
    assert abs(abs(iso.frequency_response("Wj", 4.0)) - 0.528) > 0.05


def test_band_is_butterworth_pair():
    f = np.array([0.4, 1.0, 10.0, 100.0])
    mag = np.abs(iso.frequency_response("band", f))
    assert mag[0] == pytest.approx(2 ** -0.5, rel=1e-3)  # HP corner (LP ~1)
    assert mag[3] == pytest.approx(2 ** -0.5, rel=1e-3)
    assert mag[2] == pytest.approx(1.0, abs=2e-3)


def test_weightings_tuple():
    assert iso.WEIGHTINGS == ("Wk", "Wd", "We", "Wc", "Wj", "Wf", "band")


# ---------------------------------------------------------------------------
# Analog models
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", iso.WEIGHTINGS)
def test_analog_ss_matches_frequency_response(name):
    A, B, C, D = iso.analog_ss(name)
    n = A.shape[0]
    assert A.shape == (n, n) and B.shape == (n, 1) and C.shape == (1, n)
    assert D.shape == (1, 1)
    assert all(M.dtype == np.float64 for M in (A, B, C, D))
    f = np.logspace(-3, 3, 241)
    h_ss = np.array([
        (C @ np.linalg.solve(2j * np.pi * fi * np.eye(n) - A, B) + D)[0, 0]
        for fi in f
    ])
    h = iso.frequency_response(name, f)
    assert np.max(np.abs(h_ss - h) / np.abs(h)) < 1e-9
    # well scaled: entries bounded by the largest section frequency (rad/s)
    assert np.max(np.abs(A)) < 2 * 2 * np.pi * 100 * 1.5
    assert np.all(np.real(np.linalg.eigvals(A)) < 0)


@pytest.mark.parametrize("name", ("Wk", "Wd", "We", "Wc", "Wj"))
def test_band_tap_is_the_band_filter(name):
    """The band-limiting stage of the cascade (read by C_band) is the "band" filter exactly, and the
    full output is still the weighting: the simulator reads both signals from the same states."""
    A, B, C, D, Cb = iso.analog_ss_band_tap(name)
    n = A.shape[0]
    f = np.logspace(-2, 3, 201)
    X = np.array([np.linalg.solve(2j * np.pi * fi * np.eye(n) - A, B)[:, 0] for fi in f])
    hb = X @ Cb[0]
    hw = X @ C[0] + D[0, 0]
    assert np.max(np.abs(hb / iso.frequency_response("band", f) - 1)) < 1e-9
    assert np.max(np.abs(hw / iso.frequency_response(name, f) - 1)) < 1e-9


def test_band_tap_refuses_other_band_limits():
    with pytest.raises(ValueError, match="band-limiting"):
        iso.analog_ss_band_tap("Wf")  # 0.08-0.63 Hz band


@pytest.mark.parametrize("name", iso.WEIGHTINGS)
def test_zpk_tf_consistent(name):
    f = np.logspace(-2, 2.5, 50)
    h = iso.frequency_response(name, f)
    z, p, k = iso.analog_zpk(name)
    _, hz = signal.freqs_zpk(z, p, k, worN=2 * np.pi * f)
    assert np.max(np.abs(hz - h) / np.abs(h)) < 1e-10
    b, a = iso.analog_tf(name)
    _, ht = signal.freqs(b, a, worN=2 * np.pi * f)
    assert np.max(np.abs(ht - h) / np.abs(h)) < 1e-6


def test_frequency_response_shape_and_validation():
    f = np.array([[1.0, 2.0], [3.0, 0.0]])
    h = iso.frequency_response("Wk", f)
    assert h.shape == f.shape and np.iscomplexobj(h)
    assert h[1, 1] == 0
    assert np.ndim(iso.frequency_response("Wd", 1.0)) == 0
    with pytest.raises(ValueError):
        iso.frequency_response("Wk", [-1.0, 1.0])
    with pytest.raises(ValueError):
        iso.frequency_response("Wk", [np.nan])


@pytest.mark.parametrize(
    "call",
    [
        lambda: iso.frequency_response("Wz", [1.0]),
        lambda: iso.analog_ss("wk"),
        lambda: iso.analog_zpk("W"),
        lambda: iso.analog_tf(None),
        lambda: iso.discrete_sos("Wb", 1000.0),
        lambda: iso.StreamingWeighting("Wh", 1000.0),
        lambda: iso.weight_signal("Wm", np.zeros(10), 1000.0),
        lambda: iso.weighted_rms_from_psd("x", [0, 1], [1, 1]),
    ],
)
def test_unknown_name(call):
    with pytest.raises(ValueError, match="Wk, Wd, We, Wc, Wj, Wf, band"):
        call()


# ---------------------------------------------------------------------------
# Discrete filters
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("fs", [250.0, 500.0, 1000.0, 2000.0])
@pytest.mark.parametrize("name", iso.WEIGHTINGS)
def test_discrete_response(name, fs):
    sos = iso.discrete_sos(name, fs)
    fmin = 0.02 if name == "Wf" else 0.1
    # (a) peak-referenced magnitude error < 2 % of max|W| up to fs/10 (measured
    #     max 1.2 %: Wk at fs = 250 Hz)
    f = np.logspace(np.log10(fmin), np.log10(fs / 10), 300)
    _, hd = signal.sosfreqz(sos, worN=f, fs=fs)
    ha = iso.frequency_response(name, f)
    peak = np.max(np.abs(iso.frequency_response(name, np.logspace(-2, 3, 500))))
    assert np.max(np.abs(np.abs(hd) - np.abs(ha))) < 0.02 * peak
    # (b) relative magnitude error < 2 % up to fs/20 within the table range
    #     (80 Hz; 4 Hz for Wf).  The bilinear frequency warp makes steep
    #     skirts (e.g. Wf above 4 Hz, ~f^-4) deviate more in relative terms.
    ftop = min(fs / 20, 4.0 if name == "Wf" else 80.0)
    f = np.logspace(np.log10(fmin), np.log10(ftop), 300)
    _, hd = signal.sosfreqz(sos, worN=f, fs=fs)
    ha = iso.frequency_response(name, f)
    assert np.max(np.abs(np.abs(hd) / np.abs(ha) - 1)) < 0.02


def test_discrete_sos_fs_too_low():
    with pytest.raises(ValueError, match="fs > 2"):
        iso.discrete_sos("Wk", 200.0)
    with pytest.raises(ValueError):
        iso.discrete_sos("Wk", -1.0)
    with pytest.raises(ValueError):
        iso.StreamingWeighting("Wd", 100.0)
    iso.discrete_sos("Wf", 10.0)  # Wf band ends at 0.63 Hz: fine


def test_streaming_matches_sosfilt_and_steady_state():
    fs, f0, amp = 1000.0, 5.0, 0.7
    t = np.arange(int(20 * fs)) / fs
    x = amp * np.sin(2 * np.pi * f0 * t)
    X = np.stack([x, -2.0 * x], axis=1)
    ref = iso.weight_signal("Wk", X, fs)
    assert np.allclose(ref, signal.sosfilt(iso.discrete_sos("Wk", fs), X, axis=0))

    sw = iso.StreamingWeighting("Wk", fs, n_channels=2)
    y = np.concatenate([sw.process(X[:3001]), sw.process(X[3001:3001])]
                       + [sw.process(X[i:i + 997]) for i in range(3001, len(t), 997)])
    assert y.shape == X.shape
    assert np.allclose(y, ref, rtol=1e-12, atol=1e-12)

    sw.reset()
    y_step = np.array([sw.step(X[i]) for i in range(2000)])
    assert np.allclose(y_step, ref[:2000], rtol=1e-12, atol=1e-12)

    # steady-state amplitude over the last 5 s equals |W(f0)| * amp
    tail = ref[-int(5 * fs):]
    expected = amp * abs(iso.frequency_response("Wk", f0))
    assert iso.rms(tail[:, 0]) * np.sqrt(2) == pytest.approx(expected, rel=2e-3)
    assert iso.rms(tail[:, 1]) * np.sqrt(2) == pytest.approx(2 * expected, rel=2e-3)

    with pytest.raises(ValueError):
        sw.step(np.zeros(3))
    with pytest.raises(ValueError):
        sw.process(np.zeros((4, 1)))
    with pytest.raises(AttributeError):
        sw.fs_hz = 10.0


def test_streaming_instances_independent():
    a = iso.StreamingWeighting("Wd", 500.0)
    b = iso.StreamingWeighting("Wd", 500.0)
    a.step(np.array([1.0]))
    assert np.any(a.state != 0) and np.all(b.state == 0)
    a.reset()
    assert np.all(a.state == 0)


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------
def test_vector_sum_and_a8_paper_table1():
    # Chai, Rakheja, Shangguan, Table 1: weighted rms x 0.68, y 0.85, z 0.66
    av = iso.vector_sum(0.68, 0.85, 0.66)
    assert float(av) == pytest.approx(1.66, abs=0.005)
    assert float(iso.a8(av)) == pytest.approx(1.17, abs=0.005)
    assert float(iso.a8(av, exposure_hours=8.0)) == pytest.approx(float(av))
    assert float(iso.vector_sum(1.0, 2.0, 3.0, 1, 1, 1)) == pytest.approx(np.sqrt(14))


def test_rms():
    x = np.array([[3.0, 1.0], [-3.0, 1.0]])
    assert np.allclose(iso.rms(x), [3.0, 1.0])
    assert np.allclose(iso.rms(x, axis=1), [np.sqrt(5), np.sqrt(5)])


def test_weighted_rms_from_psd_vs_time_domain():
    rng = np.random.default_rng(1)
    fs, sigma = 1000.0, 1.3
    x = rng.normal(0.0, sigma, int(400 * fs))
    y = iso.weight_signal("Wk", x, fs)[int(10 * fs):]
    f = np.linspace(0.0, fs / 2, 20001)
    psd = np.full_like(f, 2 * sigma**2 / fs)  # one-sided white PSD
    est = iso.weighted_rms_from_psd("Wk", f, psd)
    assert est == pytest.approx(iso.rms(y), rel=0.02)
    # "band" on white noise: noise bandwidth of the 2nd-order Butterworth
    # pair is pi/(2 sqrt 2) * (f2 - f1) (to <0.1 %), f1 = 0.4, f2 = 100 Hz
    band = iso.weighted_rms_from_psd("band", f, psd)
    bw = np.pi / (2 * np.sqrt(2)) * (100.0 - 0.4)
    assert band == pytest.approx(sigma * np.sqrt(2 * bw / fs), rel=2e-3)
    with pytest.raises(ValueError):
        iso.weighted_rms_from_psd("Wk", [-1.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError):
        iso.weighted_rms_from_psd("Wk", [0.0, 1.0], [1.0])
