"""Outputs for engineers: evaluate.py --csv / --export-signals, print figures,
--paper's option check, and the env's rgb_array frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import evaluate as evaluate_cli
from agents.evaluation import outputs
from agents.evaluation.episodes import AXES
from torsioride_env import metrics, plots


# ------------------------------------------------------------------------- --csv, --export-signals
@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """One small evaluation writing every output: 3 controllers (one needs the state observation,
    so two environments), 2 terrains of 1 s."""
    d = tmp_path_factory.mktemp("eval")
    paths = {k: d / n for k, n in (("json", "r.json"), ("csv", "m.csv"), ("mat", "s.mat"), ("plot", "f.svg"))}
    rc = evaluate_cli.main(["--axle", "rear", "--controller", "add,skyhook", "--episodes", "2", "--episode-s", "1",
                            "--json", str(paths["json"]), "--csv", str(paths["csv"]),
                            "--export-signals", str(paths["mat"]), "--plot", str(paths["plot"])])
    assert rc == 0
    return paths


def test_csv_one_row_per_controller_and_terrain(evaluated):
    import pandas as pd
    df = pd.read_csv(evaluated["csv"], float_precision="round_trip")  # the file holds repr(float): exact
    doc = json.loads(evaluated["json"].read_text())["controllers"]
    assert len(df) == 3 * 2 and set(df["controller"]) == set(doc) == {"passive", "add", "skyhook"}
    for col in (["A8 [m/s^2]", "a_v [m/s^2]", "axle", "load", "obs_mode", "seed", "road_holding.dlc_rms [1]",
                 "roll.ltr_peak [1]", "travel.rms_rad [rad]", "energy.damper_energy_J [J]"]
                + [metrics.csv_column(f"{k}.{a}") for k in ("weighted", "unweighted") for a in AXES]):
        assert col in df.columns, col
    assert all(c.endswith("]") for c in df.columns[df.columns.get_loc("seed") + 1:] if c not in ("steps", "terminated"))
    assert (df["axle"] == "rear").all() and set(df["seed"]) == {10000, 10001}
    # each row names the track its controller ran on (skyhook: the evaluation track, sensors by default)
    assert set(df.loc[df.controller == "skyhook", "obs_mode"]) == {"sensors"}
    for name, r in doc.items():
        assert set(df.loc[df.controller == name, "obs_mode"]) == {r["obs_mode"]}
    for name, r in doc.items():  # the JSON summary is the rms over the CSV's terrains
        rows = df[df.controller == name].sort_values("seed")
        np.testing.assert_allclose(rows["A8 [m/s^2]"], r["per_terrain"], rtol=1e-12)
        np.testing.assert_allclose(np.sqrt(np.mean(rows["weighted.z [m/s^2]"] ** 2)), r["weighted"]["z"], rtol=1e-12)
        # a_v is the vector sum of the weighted rms (1.4 x, 1.4 y, z), per terrain
        av = np.sqrt((1.4 * rows["weighted.x [m/s^2]"]) ** 2 + (1.4 * rows["weighted.y [m/s^2]"]) ** 2
                     + rows["weighted.z [m/s^2]"] ** 2)
        np.testing.assert_allclose(rows["a_v [m/s^2]"], av, rtol=1e-9)
        # the road-holding and roll figures of the summary are those of the terrains
        np.testing.assert_allclose(np.sqrt(np.mean(rows["road_holding.dlc_rms [1]"] ** 2)),
                                   r["road_holding"]["dlc_rms"], rtol=1e-12)
        assert rows["roll.ltr_peak [1]"].max() == r["roll"]["ltr_peak"]


def test_exported_signals_are_what_the_metrics_say(evaluated):
    import pandas as pd
    from scipy.io import loadmat
    m = loadmat(evaluated["mat"], simplify_cells=True)
    df = pd.read_csv(evaluated["csv"])
    assert list(m["controllers"]) == ["passive", "add", "skyhook"]
    for name in m["controllers"]:
        s = m[name]
        E, T = len(s["seeds"]), len(s["t"])
        assert (E, T) == (2, 100) and s["seat_acc"].shape == s["seat_weighted"].shape == (E, T, 5)
        assert s["ct_applied"].shape == (E, T, 2) and list(s["links"]) == [3, 4]
        np.testing.assert_allclose(s["t"][[0, -1]], [0.01, 1.0])
        for e, seed in enumerate(s["seeds"]):
            row = df[(df.controller == name) & (df.seed == seed)].iloc[0]
            rms_u = np.sqrt(np.mean(s["seat_band_limited"][e] ** 2, axis=0))
            rms_w = np.sqrt(np.mean(s["seat_weighted"][e] ** 2, axis=0))
            np.testing.assert_allclose(rms_u, [row[metrics.csv_column(f"unweighted.{a}")] for a in AXES], rtol=1e-9)
            np.testing.assert_allclose(rms_w, [row[metrics.csv_column(f"weighted.{a}")] for a in AXES], rtol=1e-9)
            # the raw signal is not the band-limited one (0.4-100 Hz), but close to it on 1 s
            raw = np.sqrt(np.mean(s["seat_acc"][e] ** 2, axis=0))
            assert np.all(np.abs(raw / rms_u - 1) < 0.5) and not np.allclose(raw, rms_u, rtol=1e-6)
        lo, hi = s["ct_applied"].min(), s["ct_applied"].max()
        assert lo > 0 and (hi > lo if name != "passive" else np.isclose(hi, lo, rtol=1e-9))


@pytest.mark.parametrize("ext", [".npz", ".csv"])
def test_signal_formats_round_trip(evaluated, tmp_path, ext):
    from scipy.io import loadmat

    m = loadmat(evaluated["mat"], simplify_cells=True)
    sets = {n: {k: np.asarray(m[n][k]) for k in ("t", "seeds", "links", "seat_acc", "seat_weighted",
                                                     "seat_band_limited", "ct_applied")} for n in m["controllers"]}
    path = tmp_path / f"s{ext}"
    outputs.write_signals(path, sets)
    if ext == ".npz":
        z = np.load(path)
        assert list(z["controllers"]) == list(sets) and list(z["axes"]) == list(AXES)
        np.testing.assert_array_equal(z["add/seat_weighted"], sets["add"]["seat_weighted"])
    else:
        import pandas as pd
        df = pd.read_csv(path, float_precision="round_trip")  # the file holds repr(float): exact
        assert len(df) == 3 * 2 * 100
        assert {"aw_z", "ab_roll", "acc_x", "ct_link3", "ct_link4"} <= set(df.columns)
        one = df[(df.controller == "skyhook") & (df.seed == 10001)]
        np.testing.assert_allclose(one["ab_pitch"], sets["skyhook"]["seat_band_limited"][1, :, 4], rtol=1e-15)
    with pytest.raises(ValueError, match="unknown format"):
        outputs.write_signals(tmp_path / "s.txt", sets)


def test_output_path_errors(tmp_path, capsys):
    for argv in (["--export-signals", str(tmp_path / "s.txt")], ["--plot", str(tmp_path / "f.jpg")],
                 ["--csv", str(tmp_path / "nowhere" / "m.csv")]):
        assert evaluate_cli.main(["--axle", "front", "--episodes", "1", *argv]) == 2
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        assert len(err) == 1 and "error" in err[0], err


def test_evaluate_plot_writes_three_figures(evaluated):
    p = evaluated["plot"]
    for f in (p, p.with_name("f_weighted.svg"), p.with_name("f_third_octave.svg")):
        assert f.read_text()[:200].lstrip().startswith(("<?xml", "<svg")), f


# ------------------------------------------------------------------------------------ figures
def _text_sizes(fig):
    from matplotlib.text import Text

    fig.canvas.draw()  # tick labels exist once drawn
    return [t.get_fontsize() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def test_print_figure_rules():
    rng = np.random.default_rng(0)
    names = ["passive", "a", "b", "c", "d", "e", "f"]  # 7 controllers: 2 rows of panels
    f = np.linspace(0.0, 50.0, 501)
    spectra = {n: (f, rng.uniform(0.5, 2.0, (501, 5)) * 1e-2) for n in names}
    fig = plots.psd_figure(spectra, "test")
    assert fig.get_figwidth() == pytest.approx(7.0)
    assert min(_text_sizes(fig)) >= plots.MIN_FONT_PT
    axes = fig.axes
    assert len(axes) == 2 * 2 * 5  # each row of PSD panels with a row of ratios to passive below
    assert max(len(ax.get_lines()) for ax in axes) <= 4
    for ax in axes:  # passive, the reference, in every panel
        assert ax.get_lines()[0].get_label() == "passive"
    drawn = {ln.get_label() for ax in axes for ln in ax.get_lines()}
    assert drawn == set(names)
    ratios = [ax for ax in axes if ax.get_ylabel() == "ratio to passive"]
    assert len(ratios) == 2
    for ax in axes[5:10]:  # the ratio row: passive's is 1, another's the quotient of the PSDs
        np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), 1.0)
        y = ax.get_lines()[1].get_ydata()
        assert y.min() > 0.25 / 1.01 and y.max() < 4.0 * 1.01 and np.ptp(y) > 0.5
    fc, rms = plots.third_octave(*spectra["a"])
    fig = plots.octave_figure({n: (fc, rms) for n in names}, "test")
    assert fig.get_figwidth() == pytest.approx(7.0) and min(_text_sizes(fig)) >= plots.MIN_FONT_PT
    assert max(len(ax.get_lines()) for ax in fig.axes) <= 4


def test_fig2_is_a_print_figure(tmp_path):
    from torsioride_env.paper import plot_fig2

    f = np.linspace(0.1, 10, 50)
    fig = plots.fig2_figure(f, {s: np.ones((50, 4)) for s in ("front", "rear", "both")}, "t")
    assert fig.get_figwidth() == pytest.approx(7.0) and min(_text_sizes(fig)) >= plots.MIN_FONT_PT
    assert max(len(ax.get_lines()) for ax in fig.axes) <= 4
    plot_fig2(tmp_path / "fig2.pdf")
    assert (tmp_path / "fig2.pdf").read_bytes()[:5] == b"%PDF-"


@pytest.mark.parametrize("ext,magic", [(".pdf", b"%PDF-"), (".png", b"\x89PNG"), (".svg", b"<?xml")])
def test_figure_type_by_extension(tmp_path, ext, magic):
    fig, axs = plots.new_figure(1, 1, 2.0)
    axs[0, 0].plot([0, 1], [0, 1])
    plots.save(fig, tmp_path / f"f{ext}")
    assert (tmp_path / f"f{ext}").read_bytes()[:len(magic)] == magic
    with pytest.raises(ValueError, match="unknown figure type"):
        plots.save(fig, tmp_path / "f.jpg")


def test_third_octave_of_a_sine_and_of_white_noise():
    fs, T = 100.0, 200.0
    t = np.arange(int(fs * T)) / fs
    x = 0.8 * np.sin(2 * np.pi * 5.0 * t)  # rms 0.8 / sqrt(2), all of it in the 5 Hz band
    f, P = plots.welch_psd(x[None, :, None], fs)
    fc, rms = plots.third_octave(f, P)
    k = int(np.argmin(np.abs(fc - 5.0)))
    assert fc[k] == pytest.approx(10 ** 0.7)  # the base-10 band centre 5.01 Hz
    assert rms[k, 0] == pytest.approx(0.8 / np.sqrt(2), rel=0.02)
    assert np.delete(rms[:, 0], k).max() < 0.05 * rms[k, 0]
    noise = np.random.default_rng(1).standard_normal(int(fs * T))  # white: variance 1 over 0-50 Hz
    f, P = plots.welch_psd(noise[None, :, None], fs)
    fc, rms = plots.third_octave(f, P, f_lo=1.0, f_hi=40.0)
    lo, hi = fc[0] * 10 ** -0.05, fc[-1] * 10 ** 0.05
    assert np.sum(rms[:, 0] ** 2) == pytest.approx((hi - lo) / 50.0, rel=0.05)
    assert np.all(np.diff(np.log(rms[:, 0] ** 2)) > 0)  # band power ~ bandwidth ~ centre frequency


# ------------------------------------------------------------------------------------ --paper
@pytest.mark.parametrize("extra", [["--axle", "front"], ["--speed-kmh", "7"], ["--load=loaded"], ["--episodes", "3"]])
def test_paper_rejects_the_options_it_would_ignore(extra, capsys):
    assert evaluate_cli.main(["--paper", *extra]) == 2
    cap = capsys.readouterr()
    err = [ln for ln in cap.err.splitlines() if ln.strip()]
    assert len(err) == 1 and "error" in err[0] and extra[0].split("=")[0] in err[0], err
    assert "Table" not in cap.out  # nothing computed


# ------------------------------------------------------------------------------------ render
def test_render_frames_follow_the_vehicle():
    import gymnasium as gym

    import torsioride_env  # noqa: F401

    env = gym.make("TorsioRide-v0", axle="both", render_mode="rgb_array", episode_s=2.0, preroll_s=0.5)
    env.reset(seed=3)
    a = env.unwrapped.passive_action()
    env.step(a)
    first = env.render()
    assert first.shape == (360, 640, 3) and first.dtype == np.uint8 and first.flags.writeable
    keep = first.copy()
    for _ in range(60):
        env.step(a)
    later = env.render()
    np.testing.assert_array_equal(first, keep)  # a frame is the caller's copy, not the canvas
    changed = np.any(later != first, axis=2)
    assert changed.mean() > 0.01  # terrain, vehicle, trace and time moved
    rows, cols = np.nonzero(changed)
    assert rows.min() < 120 and rows.max() > 250  # in the side view (top) and in the trace (bottom)
    env.reset(seed=3)  # a new episode: the trace starts again, same terrain -> the first frame again
    env.step(a)
    np.testing.assert_array_equal(env.render(), first)
    env.close()
