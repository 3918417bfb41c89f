"""Shared helpers for the apf_ocp test suite.

Everything here is independent of the code under test: reference currents are
written in NumPy from the thesis equations, and the "tight" integrator is
CVODES built only from ``Model.dynamics``.  Its tolerances are 1e-14: at 1e-12
CVODES's own global error on a 0.5 s step reaches ~8e-9 m, too close to the
1e-8 m the tests demand (checked against DOP853 in test_model.py).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, settings

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "problems" / "thesis"
MOTORBOAT_TOML = THESIS / "motorboat.toml"
SAILBOAT_TOML = THESIS / "sailboat_table_3_1.toml"
THESIS_FILES = (MOTORBOAT_TOML, SAILBOAT_TOML)

settings.register_profile(
    "apf_ocp", max_examples=60, deadline=None, derandomize=True, database=None, report_multiple_bugs=False,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.load_profile("apf_ocp")

#: for expensive properties: report a failing example as found, without shrinking it
NO_SHRINK = (Phase.explicit, Phase.reuse, Phase.generate)


def load_toml(path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


# --------------------------------------------------------------- reference current (Eq. 3.1-3.4)

def parabolic_np(y, width, u_max):
    """Eq. 3.1: U = 4 U_max y (h - y) / h^2."""
    return 4.0 * u_max * y * (width - y) / width ** 2


def sandbar_np(x, y, xc, yc, sx, sy, u_max):
    """Eq. 3.2: u_max exp(-((x - xc)^2 / (2 sx^2) + (y - yc)^2 / (2 sy^2)))."""
    return u_max * np.exp(-((x - xc) ** 2 / (2 * sx ** 2) + (y - yc) ** 2 / (2 * sy ** 2)))


def thesis_current_np(data: dict, x, y):
    """Eq. 3.3-3.4 for a TOML-shaped thesis scenario: (U, V)."""
    s = data["stream"]
    u = parabolic_np(y, s["width"], s["u_max"])
    for b in s.get("sandbars", []):
        u = u + sandbar_np(x, y, b["xc"], b["yc"], b["sigma_x"], b["sigma_y"], b["u_max"])
    return u, 0.0 * y


# --------------------------------------------------------------- tight integrator

_INTEGRATORS: dict = {}


def tight_integrator(model, dt: float):
    """CVODES with abstol = reltol = 1e-14 over [0, dt] of ``model.dynamics``, the
    control held as a parameter; cached per (model, dt)."""
    key = (id(model), float(dt))
    if key not in _INTEGRATORS:
        x = ca.MX.sym("x", model.nx)
        u = ca.MX.sym("u", model.nu)
        dae = {"x": x, "p": u, "ode": model.dynamics(x, u, 0.0)}
        opts = {"abstol": 1e-14, "reltol": 1e-14, "max_num_steps": 1000000}
        _INTEGRATORS[key] = (model, ca.integrator("tight", "cvodes", dae, 0.0, float(dt), opts))
    return _INTEGRATORS[key][1]


def integrate_tight(model, x0, u, dt: float) -> np.ndarray:
    F = tight_integrator(model, dt)
    return np.asarray(F(x0=ca.DM(np.asarray(x0, float)), p=ca.DM(np.asarray(u, float)))["xf"]).ravel()


def as_np(value) -> np.ndarray:
    return np.asarray(ca.DM(value)).ravel() if not isinstance(value, np.ndarray) else value.ravel()


@pytest.fixture(scope="session")
def motorboat_data():
    return load_toml(MOTORBOAT_TOML)


@pytest.fixture(scope="session")
def sailboat_data():
    return load_toml(SAILBOAT_TOML)


def model_controls(scenario, result) -> np.ndarray:
    """A Result's controls (report units) as rows in model units (sail angle in rad)."""
    names = [n for n in result.controls if n != "t"]
    rows = np.array([result.controls[n] for n in names], float).T
    if "sail_angle_deg" in names:
        rows[:, names.index("sail_angle_deg")] = np.radians(rows[:, names.index("sail_angle_deg")])
    assert [n.replace("_deg", "") for n in names] == list(scenario.vehicle.controls)
    return rows


# --------------------------------------------------------------- no trajectory leaves the river

def _river_checked(metrics):
    """Every Result is built from metrics(model, states, ...): check there, for every run of
    every test, that no trajectory point lies outside the river [0, width]."""
    def checked(model, states, controls, t):
        width = model.scenario.width
        if width is not None and len(states):
            ys = np.asarray(states)[:, 1]
            assert ys.min() >= 0.0 and ys.max() <= width, (
                f"{model.scenario.name}: a trajectory leaves the river: y in [{ys.min()!r}, {ys.max()!r}], "
                f"width {width!r}")
        return metrics(model, states, controls, t)
    checked.wrapped = metrics
    return checked


import apf_ocp.sim.simulate as _simulate  # noqa: E402

if not hasattr(_simulate.metrics, "wrapped"):
    _simulate.metrics = _river_checked(_simulate.metrics)
