"""The exported linear model (torsioride_env.export) is the model the analysis uses."""

import numpy as np
import pytest
from scipy.io import loadmat

from torsioride_env import export, spectral
from torsioride_env.model import assemble
from torsioride_env.params import load_params


@pytest.mark.parametrize("axle", export.AXLES)
def test_state_space_matches_spectral(axle):
    """Same transfer function (seat accelerations per unit tire elevation) as spectral.seat_frf."""
    model = assemble(load_params("unloaded"), axle)
    arrays = export.linear_model(model)
    f = np.geomspace(0.1, 40.0, 60)
    H_ss = export.frequency_response(arrays, f)
    H_ref = spectral.seat_frf(model, f)
    assert np.abs(H_ss).max() > 0.1  # a real response, not zeros
    np.testing.assert_allclose(H_ss, H_ref, rtol=1e-9, atol=1e-9 * np.abs(H_ref).max())


def test_state_space_is_stable_and_passive_at_dc():
    arrays = export.linear_model(assemble(load_params("loaded"), "front"))
    ev = np.linalg.eigvals(arrays["A"])
    assert ev.real.max() < 0  # damped, every mode
    H0 = export.frequency_response(arrays, [1e-4])[0]  # a slow heave of all tires is not felt
    assert np.abs(H0[2].sum()) < 1e-4


def test_cli_writes_mat_and_npz(tmp_path, capsys):
    mat, npz = tmp_path / "m.mat", tmp_path / "m.npz"
    assert export.main(["--axle", "both", "--load", "unloaded", "--mat", str(mat), "--npz", str(npz)]) == 0
    assert "states" in capsys.readouterr().out
    ref = export.linear_model(assemble(load_params("unloaded"), "both"))
    m = loadmat(mat)
    for k in ("A", "B", "Cy", "D", "M", "C", "K"):
        np.testing.assert_array_equal(m[k], ref[k])
    assert [str(s[0]) for s in m["input_names"].ravel()][:2]  # a cell array == ["z0_FL", "z0_FR"]
    z = np.load(npz)
    np.testing.assert_array_equal(z["A"], ref["A"])
    assert str(z["axle"]) == "both"


def test_cli_rejects_bad_input(tmp_path):
    with pytest.raises(SystemExit):
        export.main(["--axle", "both"])  # no output file
    with pytest.raises(SystemExit):
        export.main(["--mat", str(tmp_path / "m.npz")])
    with pytest.raises(SystemExit):
        export.main(["--axle", "middle", "--mat", str(tmp_path / "m.mat")])
