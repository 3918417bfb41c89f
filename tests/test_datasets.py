"""The sample flow datasets (apf_ocp.world.datasets): what the files hold is what the formulas
give, the double gyre conserves mass, the tide reverses with the M2 period."""
from __future__ import annotations

import math

import numpy as np
import pytest

from apf_ocp.world import datasets as D

xr = pytest.importorskip("xarray")  # the [data] extra; [test] includes it


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return D.write_samples(tmp_path_factory.mktemp("flows"))


def test_the_files_are_small_cf_grids_of_their_formulas(files):
    for path, formula in zip(files, (D.double_gyre_velocity, D.tidal_river_velocity)):
        assert path.stat().st_size < 1_000_000
        ds = xr.open_dataset(path, engine="scipy", decode_times=False)
        assert ds.u.dims == ("time", "y", "x") and ds.v.dims == ("time", "y", "x")
        assert ds.u.attrs["units"] == "m s-1" and ds.x.attrs["units"] == "m" and ds.time.attrs["units"] == "s"
        T, Y, X = np.meshgrid(ds.time.values, ds.y.values, ds.x.values, indexing="ij")
        u, v = formula(X, Y, T)
        np.testing.assert_allclose(ds.u.values, u, atol=1e-6 * max(1.0, np.abs(u).max()))
        np.testing.assert_allclose(ds.v.values, v, atol=1e-6 * max(1.0, np.abs(v).max()))
        ds.close()


def test_the_double_gyre_is_divergence_free_and_keeps_its_walls():
    rng = np.random.default_rng(3)
    x, y, t = rng.uniform(0, 1000, 200), rng.uniform(0, 500, 200), rng.uniform(0, 3600, 200)
    h = 1e-3
    dudx = (D.double_gyre_velocity(x + h, y, t)[0] - D.double_gyre_velocity(x - h, y, t)[0]) / (2 * h)
    dvdy = (D.double_gyre_velocity(x, y + h, t)[1] - D.double_gyre_velocity(x, y - h, t)[1]) / (2 * h)
    assert np.max(np.abs(dudx + dvdy)) < 1e-8
    # no flow through the basin's walls: v = 0 at y = 0 and L, u = 0 at x = 0 and 2 L
    assert np.max(np.abs(D.double_gyre_velocity(x, 0.0 * y, t)[1])) < 1e-12
    assert np.max(np.abs(D.double_gyre_velocity(0.0 * x, y, t)[0])) < 1e-12
    assert np.max(np.abs(D.double_gyre_velocity(0.0 * x + 1000.0, y, t)[0])) < 1e-12
    # steady at t = 0: peak speed 1 m/s at the centre of each gyre's wall
    assert np.hypot(*D.double_gyre_velocity(250.0, 0.0, 0.0)) == pytest.approx(1.0)


def test_the_tidal_current_reverses_with_the_m2_period():
    assert D.M2_PERIOD_S == pytest.approx(12.42 * 3600)
    t = np.linspace(0, 2 * D.M2_PERIOD_S, 50)
    u0 = D.tidal_river_velocity(100.0, 100.0, t)[0]
    assert D.tidal_river_velocity(100.0, 100.0, t + D.M2_PERIOD_S / 2)[0] == pytest.approx(-u0, abs=1e-12)
    assert D.tidal_river_velocity(100.0, 100.0, t + D.M2_PERIOD_S)[0] == pytest.approx(u0, abs=1e-12)
    assert u0[0] == pytest.approx(1.5) and D.tidal_river_velocity(5.0, 0.0, 0.0)[0] == 0.0
    assert math.isclose(D.tidal_river_velocity(0.0, 100.0, D.M2_PERIOD_S / 4)[0], 0.0, abs_tol=1e-12)
