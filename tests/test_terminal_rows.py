"""The time-to-go terminal's rows scaled into (-1, 1) (terminal.stop_row), and the fatrop hang they
fix (issue 24, helper "strait"): a file the fuzz test wrote, whose rows reached 1e5 with Jacobian
entries of 1.2e6 off the field's cliffs, kept fatrop 1.1.8 inside its first iteration for ever (its
inertia correction loop, IpSearchDirImpl::compute_search_dir, has no bound)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import casadi as ca
import numpy as np
import pytest

import apf_ocp
from apf_ocp.guidance import terminal
from apf_ocp.guidance.hybrid import SoundRH
from apf_ocp.sim.results import STATUSES

#: the fuzz test's file (trimmed to the keys that matter): a goal on the bank's corner, a 3 m/s^2 boat that
#: believes a current 8 times the stream's (32 m/s against a field speed of 14 m/s), fatrop for the hybrid
HANG = textwrap.dedent("""\
    [stream]
    profile = "parabolic"
    width = 85
    u_max = 4
    [vehicle]
    type = "motorboat"
    accel_max = 3.0
    [mission]
    start = [100, 64]
    goal = [1.192092896e-07, 0.0]
    t_max = 3.876411502073144
    finish = "goal"
    [hybrid]
    max_iter = 11
    time_budget_s = 0.13344129821868347
    current_knowledge = 8.054736517963345
    gain = 199.0
    solver = "fatrop"
    [[islands]]
    center = [48.26185457521426, 23.887586888664053]
    semi_axes = [6, 10]
    """)


def test_a_scaled_row_has_the_sign_and_the_boundary_of_the_unscaled_one():
    """stop_row(v|v|, R) <= 0 exactly where v|v| <= R, lies in (-1, 1), and where it is 0 its gradient is the
    unscaled row's over v^2 + |R| + ROW_FLOOR (so a QP linearised there sees the same half-space)."""
    v, reach = ca.SX.sym("v"), ca.SX.sym("R")
    square = v * ca.fabs(v)
    scaled = terminal.stop_row(square, reach, v ** 2)
    f = ca.Function("f", [v, reach], [scaled, ca.gradient(scaled, ca.vertcat(v, reach))])
    rng = np.random.default_rng(3)
    for vv, rr in zip(rng.normal(0, 30, 400), rng.normal(0, 1e4, 400) * rng.uniform(0, 1, 400) ** 4):
        value = float(f(vv, rr)[0])
        assert -1.0 < value < 1.0
        if abs(vv * abs(vv) - rr) > 1e-9 * (vv ** 2 + abs(rr) + 1):
            assert (value <= 0) == (vv * abs(vv) <= rr)
    for rr in (0.5, 20.0, 3e4):  # on the boundary v = sqrt(R)
        vv = np.sqrt(rr)
        grad = np.asarray(f(vv, rr)[1]).ravel()
        assert grad == pytest.approx(np.array([2 * vv, -1.0]) / (2 * rr + terminal.ROW_FLOOR), rel=1e-9)


@pytest.fixture(scope="module")
def hang_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("hang") / "hang.toml"
    path.write_text(HANG)
    return path


def test_the_rows_stay_of_order_one_where_the_field_has_cliffs(hang_file):
    """At the APF's rollout, the first guess of the hang, the terminal rows are within (-1, 1) and their
    Jacobian entries at most 1e3 (unscaled: the goal row 1.7e5, its entries 1.2e6)."""
    sc = apf_ocp.load_scenario(hang_file, ["hybrid.solver='ipopt'"])
    rh = SoundRH(sc)
    nlp = rh.nlp
    x = np.array(list(sc.start) + [0.0, 0.0])
    p, w0 = rh.parameters(x, 0.0), rh.first_guess(x, 0.0)
    g = ca.Function("g", [nlp.nlp["x"], nlp.nlp["p"]], [nlp.nlp["g"], ca.jacobian(nlp.nlp["g"], nlp.nlp["x"])])
    values, jac = g(w0, p)
    values, jac = np.asarray(values).ravel(), np.asarray(ca.DM(jac).full())
    xN, pN = ca.SX.sym("x", 4), ca.SX.sym("p", nlp.np)
    rows = terminal.terminal_constraints(sc, rh.planner)(xN, pN).shape[0]
    assert rows == 4  # closing, near-goal, the two banks (no island rows: not slow to stop); g ends with them
    assert np.all(np.abs(values[-rows:]) < 1.0)
    assert np.abs(jac[-rows:]).max() < 1e3


def test_fatrop_returns_on_the_file_that_hung_it(hang_file):
    """The whole run, in a subprocess so that a regression fails instead of hanging: a clean answer (exit 0
    or 1, a status) within minutes; before, the first solve never returned."""
    code = ("import apf_ocp, sys; r = apf_ocp.solve(sys.argv[1], 'hybrid'); "
            "print(r.status, r.counters.get('fallback_steps'))")
    done = subprocess.run([sys.executable, "-c", code, str(hang_file)], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[0] in STATUSES, done.stdout
