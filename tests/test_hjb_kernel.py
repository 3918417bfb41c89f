"""The time-to-go sweeps' compiled kernel (apf_ocp/zermelo/sweeps.c, kernel.py) against the NumPy
path (issue 24, part 4): the same T on grids with a uniform current (and Zermelo's closed form),
a shear faster than the boat, an island, a running cost and an anisotropic boat; the same feet;
the build cached by its source's hash; the NumPy fallback without a compiler."""
from __future__ import annotations

import dataclasses
import math
import os
import shutil
import warnings

import numpy as np
import pytest

from apf_ocp.errors import ScenarioError
from apf_ocp.zermelo import hjb, kernel
from apf_ocp.zermelo.hjb import UNREACHABLE, ZermeloGrid, solve_zermelo

needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC") or "cc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def kernel_cache(tmp_path_factory):
    """One cache folder for the module's compiled kernel (built once, not in ~/.cache)."""
    return str(tmp_path_factory.mktemp("apf_cache"))


@pytest.fixture
def cached(monkeypatch, kernel_cache):
    monkeypatch.setenv("APF_OCP_CACHE", kernel_cache)
    monkeypatch.delenv("APF_OCP_HJB_KERNEL", raising=False)
    monkeypatch.delenv("CC", raising=False)


def box(n=41, side=10.0):
    x = np.linspace(0.0, side, n)
    X, Y = np.meshgrid(x, x)
    return x, X, Y


def uniform_grid():
    x, X, Y = box()
    return ZermeloGrid(x, x, np.full(X.shape, 0.3), np.full(X.shape, 0.1), 1.0, (7.0, 8.0))


def shear_grid():
    """u = 1.5 (y - 2) / 8 m/s: at the top, half again the boat's speed, so a region upstream of the
    goal cannot reach it (the cutoff's and UNREACHABLE's paths)."""
    x, X, Y = box()
    return ZermeloGrid(x, x, 1.5 * (Y - 2.0) / 8.0, np.zeros(X.shape), 1.0, (5.0, 9.0))


def island_grid():
    x, X, Y = box()
    blocked = np.hypot(X - 5.0, Y - 5.0) < 2.0
    return ZermeloGrid(x, x, 0.2 + 0.0 * X, 0.1 * np.sin(X), 1.0, (5.0, 9.0), blocked=blocked)


def cost_grid():
    x, X, Y = box()
    cost = 1.0 + 3.0 * np.exp(-((X - 4.0) ** 2 + (Y - 5.0) ** 2))
    return ZermeloGrid(x, x, 0.1 * Y / 10.0, np.zeros(X.shape), 1.0, (8.0, 8.0), cost=cost)


def anisotropic_grid():
    """A sailboat-like polar: fast reaching across a wind from the north-east, slow upwind, and a kink."""
    x, X, Y = box()

    def speed(theta):
        theta = np.asarray(theta, float)
        return 0.4 + 0.5 * (1.0 + np.cos(theta - 3.9)) + 0.3 * np.maximum(0.0, -np.sin(theta))
    return ZermeloGrid(x, x, 0.2 * np.cos(Y / 3.0), np.zeros(X.shape), speed, (2.0, 8.0))


GRIDS = {"uniform": uniform_grid, "shear": shear_grid, "island": island_grid, "cost": cost_grid,
         "anisotropic": anisotropic_grid}


def both_paths(monkeypatch, grid, tol=1e-9):
    monkeypatch.setenv("APF_OCP_HJB_KERNEL", "numpy")
    T_numpy, info_numpy = solve_zermelo(grid, tol=tol)
    monkeypatch.delenv("APF_OCP_HJB_KERNEL")
    T_c, info_c = solve_zermelo(grid, tol=tol)
    return (T_numpy, info_numpy), (T_c, info_c)


@needs_cc
@pytest.mark.parametrize("name", sorted(GRIDS))
def test_the_compiled_kernel_and_numpy_give_the_same_field(name, cached, monkeypatch):
    grid = GRIDS[name]()
    (T_n, info_n), (T_c, info_c) = both_paths(monkeypatch, grid)
    assert info_n["kernel"] == "numpy" and info_c["kernel"] == "compiled"
    assert info_n["converged"] and info_c["converged"]
    reach = T_n < UNREACHABLE / 2
    assert np.array_equal(reach, T_c < UNREACHABLE / 2)
    assert reach.mean() > 0.5
    assert np.max(np.abs(T_c[reach] - T_n[reach]) / T_n[reach].clip(1e-3)) <= 1e-9
    assert abs(info_c["sweeps"] - info_n["sweeps"]) <= 1
    if name == "shear":
        assert not reach.all()  # the current beats the boat upstream of the goal
    if name == "island":
        assert np.all(T_c[grid.blocked] >= UNREACHABLE / 2)


@needs_cc
@pytest.mark.parametrize("name", ["island", "anisotropic"])
def test_the_threaded_solve_gives_the_serial_field_bit_for_bit(name, cached, monkeypatch):
    """On two cores the coarse solve and the columns' feet run in threads beside the fine solve: the
    field must not change by a bit (nothing is shared between them), nor may an error be lost."""
    grid = GRIDS[name]()
    monkeypatch.setattr(kernel, "_cores", lambda: 2)
    T_threads, info_threads = solve_zermelo(grid, tol=1e-9)
    monkeypatch.setattr(kernel, "_cores", lambda: 1)
    T_serial, info_serial = solve_zermelo(grid, tol=1e-9)
    assert np.array_equal(T_threads, T_serial)
    assert info_threads == info_serial
    for cores in (1, 2):  # run now, or in a thread: the error reaches result() either way
        monkeypatch.setattr(kernel, "_cores", lambda: cores)
        with pytest.raises(ZeroDivisionError):
            kernel.in_background(lambda: 1 / 0).result()


@needs_cc
def test_the_uniform_current_field_matches_zermelos_closed_form(cached):
    grid = uniform_grid()
    T, info = solve_zermelo(grid)
    X, Y = np.meshgrid(grid.x, grid.y)
    exact = hjb.uniform_time(grid.speed_of, grid.goal, X, Y, grid.u, grid.v)  # in a uniform current the straight line is optimal: exact everywhere
    assert info["kernel"] == "compiled"
    far = np.hypot(X - grid.goal[0], Y - grid.goal[1]) > 3.0
    relative = np.abs(T[far] - exact[far]) / exact[far]
    assert relative.max() < 0.01  # first-order error on a 0.25 m grid over a 10 m box


@needs_cc
def test_the_feet_computed_in_c_are_numpys(cached):
    grid = dataclasses.replace(anisotropic_grid(), cost=cost_grid().cost)
    theta = np.linspace(0.0, 2 * math.pi, hjb.HEADINGS, endpoint=False)
    speed = grid.speed_of(theta)
    hx, hy = grid.x[1] - grid.x[0], grid.y[1] - grid.y[0]
    library = kernel.load()
    cone = hjb.factored_cone(grid)
    assert cone["on"]  # the anisotropic boat's slowest speed beats the current at the goal: T0 factored out
    for axis in (0, 1):
        ours = hjb._feet(grid, axis, cone)
        theirs = kernel.feet(library, axis, grid.x, grid.y, grid.u, grid.v, grid.cost, speed * np.cos(theta),
                             speed * np.sin(theta), cone, hx, hy, hjb.MAX_CELLS * min(hx, hy))
        for key in ("tau", "corner", "sx", "sy"):
            mine = theirs[key] if axis == 0 else theirs[key].transpose(1, 0, 2)  # columns: line by line
            np.testing.assert_allclose(mine, ours[key], rtol=1e-12, atol=1e-12, err_msg=key)
        assert np.any(ours["tau"] >= UNREACHABLE)  # some feet leave the grid


def test_the_refinements_speed_table_is_exact_for_a_constant_speed_and_close_otherwise():
    constant = hjb.speed_table(uniform_grid())
    theta = np.linspace(-0.2, 2 * math.pi + 0.2, 1001)
    assert np.all(hjb.tabulated_speed(constant, theta) == 1.0)
    grid = anisotropic_grid()
    table = hjb.speed_table(grid)
    error = np.abs(hjb.tabulated_speed(table, theta) - grid.speed(theta))
    # linear interpolation's bound h^2 / 8 max|V''| (|V''| <= 0.5 + 0.3; the kinks at 0 and pi are table nodes)
    assert error.max() <= (2 * math.pi / hjb.SPEED_TABLE) ** 2 / 8 * 0.8


@needs_cc
def test_the_kernel_is_built_once_per_source_and_loaded_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))
    monkeypatch.delenv("APF_OCP_HJB_KERNEL", raising=False)
    monkeypatch.setattr(kernel, "_libraries", {})
    builds = []
    real_build = kernel.build

    def counting_build(text, path):
        builds.append(path)
        real_build(text, path)
    monkeypatch.setattr(kernel, "build", counting_build)
    first = kernel.load()
    assert first is not None and len(builds) == 1
    folder = tmp_path / "kernels"
    assert [p.name for p in folder.iterdir()] == [os.path.basename(builds[0])]  # no temporary file left
    monkeypatch.setattr(kernel, "_libraries", {})  # a new process: the library is on disk
    assert kernel.load() is not None and len(builds) == 1
    text = kernel.source() + "\n/* a changed kernel */\n"
    monkeypatch.setattr(kernel, "source", lambda: text)
    assert kernel.load() is not None and len(builds) == 2 and builds[1] != builds[0]
    assert sorted(p.name for p in folder.iterdir()) == sorted(os.path.basename(b) for b in builds)
    T, info = solve_zermelo(uniform_grid())
    assert info["kernel"] == "compiled" and info["converged"]


@needs_cc
def test_without_a_compiler_the_field_is_solved_in_numpy_with_one_warning(tmp_path, monkeypatch, cached):
    grid = shear_grid()
    T_compiled, info = solve_zermelo(grid)
    assert info["kernel"] == "compiled"
    monkeypatch.setenv("APF_OCP_CACHE", str(tmp_path))  # nothing built there
    monkeypatch.setenv("CC", "/nonexistent")
    monkeypatch.setattr(kernel, "_warned", False)
    with pytest.warns(RuntimeWarning, match="solved in NumPy"):
        T, info = solve_zermelo(grid)
    assert info["kernel"] == "numpy"
    reach = T < UNREACHABLE / 2
    assert np.max(np.abs(T[reach] - T_compiled[reach]) / T[reach].clip(1e-3)) <= 1e-9
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert solve_zermelo(grid)[1]["kernel"] == "numpy"
    assert not [w for w in caught if "NumPy" in str(w.message)]  # once per process


def test_a_bad_kernel_choice_names_the_variable(monkeypatch):
    monkeypatch.setenv("APF_OCP_HJB_KERNEL", "fortran")
    with pytest.raises(ScenarioError, match="APF_OCP_HJB_KERNEL"):
        solve_zermelo(uniform_grid())


@needs_cc
@pytest.mark.parametrize("name", ["uniform", "cost", "anisotropic", "shear"])
def test_the_factored_first_order_solve_is_the_same_in_both_paths(name, cached, monkeypatch):
    """The cone's correction (hjb.factored_cone) in the feet and at the refined heading: C and NumPy
    agree on the first-order solve alone too (the extrapolated one above adds the coarse solve)."""
    grid = GRIDS[name]()
    monkeypatch.setenv("APF_OCP_HJB_KERNEL", "numpy")
    T_n, info_n = solve_zermelo(grid, extrapolate=False)
    monkeypatch.delenv("APF_OCP_HJB_KERNEL")
    T_c, info_c = solve_zermelo(grid, extrapolate=False)
    assert info_c["kernel"] == "compiled" and info_n["kernel"] == "numpy"
    assert info_n["cone"] == info_c["cone"] == (name != "shear")  # the shear beats the boat at the goal
    reach = T_n < UNREACHABLE / 2
    assert np.array_equal(reach, T_c < UNREACHABLE / 2) and reach.mean() > 0.5
    assert np.max(np.abs(T_c[reach] - T_n[reach]) / T_n[reach].clip(1e-3)) <= 1e-9


def test_the_diamond_angle_is_monotone_in_the_angle_and_its_table_is_the_speed_there():
    """T0's direction (hjb.diamond_angle: no atan2) runs 0 -> 4 once round the circle, and the cone's
    speed table holds the speed function at the table's directions (linear in between)."""
    theta = np.linspace(-math.pi + 1e-9, math.pi - 1e-9, 2001)
    p = hjb.diamond_angle(np.cos(theta), np.sin(theta))
    shifted = np.mod(p - 2.0, 4.0)  # from theta = -pi, where p is 2: increasing all the way round
    assert np.all(np.diff(shifted) > 0) and 0 <= p.min() and p.max() <= 4
    assert [float(hjb.diamond_angle(*d)) for d in ((1, 0), (0, 1), (-1, 0), (0, -1), (0, 0))] == [0, 1, 2, 3, 0]
    grid = anisotropic_grid()
    table = hjb.cone_speed_table(grid)
    n = table.size - 1
    for j in (0, 1, 777, n // 4, n // 2 + 3, n - 1):
        q = 4.0 * j / n
        x, y = [(1 - q, q), (1 - q, 2 - q), (q - 3, 2 - q), (q - 3, q - 4)][min(int(q), 3)]
        assert math.isclose(float(hjb.diamond_speed(table, q)), float(grid.speed_of(math.atan2(y, x))), rel_tol=1e-12)
