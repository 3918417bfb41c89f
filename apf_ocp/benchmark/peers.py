"""Peers: other methods and libraries that solve the same minimum-time OCP, as plugins.

``PEERS[name](scenario) -> dict(t_f, success, build_s, solve_s, iterations, note)``.
Each reads the scenario it is given (start, goal, stream, sandbars, wind, drag
bound, ``ocp.nodes``) and refuses, with ValueError, one it cannot express.
Their t_f is recorded beside their time, so a fast wrong answer shows.

- ``thesis_port``: the thesis's own method, Listings B.4-B.6 (fmincon's SQP on a
  single-shooting transcription with finite differences), ported to SciPy's
  SLSQP.  Its dynamics are Listing B.6's closed form: a parabolic stream, no
  sandbars (as the Listings), so on Table 3.1 it solves a slightly different problem.
- ``rockit``: the same OCP written in rockit (MultipleShooting, IPOPT), with the
  sandbars in its dynamics (optional extra ``[peers]``).  Run in a fresh process.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..world.fields import ParabolicStream, Sandbar, SumField
from ..world.vehicles import Sailboat


def _sailboat_on_a_stream(scenario):
    """(stream, sandbars, wind, vehicle) of a sailboat on a parabolic stream, or ValueError."""
    parts = scenario.current.parts if isinstance(scenario.current, SumField) else (scenario.current,)
    streams = [p for p in parts if isinstance(p, ParabolicStream)]
    bars = [p for p in parts if isinstance(p, Sandbar)]
    if len(streams) != 1 or len(streams) + len(bars) != len(parts):
        raise ValueError("the peers model a parabolic stream with sandbars")
    if not isinstance(scenario.vehicle, Sailboat) or scenario.wind is None:
        raise ValueError("the peers model the Appendix A sailboat in a wind")
    if scenario.mission.start_velocity != (0.0, 0.0) or scenario.mission.goal_velocity != (0.0, 0.0):
        raise ValueError("the peers go from rest to rest")
    return streams[0], bars, scenario.wind, scenario.vehicle


def listing_b6_states(z, N, A, h, u_max, w_max, beta_deg, dx=0.0):
    """Listing B.6's recursion; returns x, y, u_sw, v_sw (each N+1)."""
    theta, dy, tf = z[:N], z[N:2 * N], z[-1]
    dT = tf / N
    C = w_max * np.cos(np.radians(theta - beta_deg))
    sinT, cosT = np.sin(np.radians(theta)), np.cos(np.radians(theta))
    x, y = np.empty(N + 1), np.empty(N + 1)
    u, v = np.empty(N + 1), np.empty(N + 1)
    x[0], y[0], u[0], v[0] = A[0], A[1], 0.0, 0.0
    vrm = u_max
    for i in range(N):
        csin = C[i] * sinT[i]
        u[i + 1] = u[i] + dT * (C[i] * cosT[i] - dx)
        v[i + 1] = v[i] + dT * (csin - dy[i])
        x[i + 1] = (x[i] + dT * (u[i] + (dT / 2) * (C[i] * cosT[i] - dx)) + (4 * vrm / h ** 2) * (
            dT ** 4 * ((dy[i] * v[i]) / 4 - (csin * v[i]) / 4)
            + h * ((csin / 6 - dy[i] / 6) * dT ** 3 + (v[i] * dT ** 2) / 2 + y[i] * dT)
            - dT ** 3 * (v[i] ** 2 / 3 - (dy[i] * y[i]) / 3 + (csin * y[i]) / 3)
            - dT * y[i] ** 2
            - dT ** 5 * ((csin ** 2) / 20 - (csin * dy[i]) / 10 + dy[i] ** 2 / 20)
            - dT ** 2 * v[i] * y[i]))
        y[i + 1] = y[i] + dT * (v[i] + (dT / 2) * (csin - dy[i]))
    return x, y, u, v


def solve_thesis_port(N=30, A=(80.0, 0.0), B=(120.0, 200.0), h=200.0, u_max=10.0, w_max=10.0,
                      beta_deg=130.0, z0=None, drag_max=2.0, maxiter=1000):
    """Listings B.4-B.6 with SLSQP (forward differences, as fmincon by default)."""
    from scipy.optimize import minimize

    if z0 is None:  # Listing B.4's initial guess
        z0 = np.concatenate([110.0 * np.ones(N), 5.0 * np.ones(N), [18.0]])
    lb = np.concatenate([(beta_deg - 90) * np.ones(N), np.zeros(N), [0.0]])
    ub = np.concatenate([(beta_deg + 90) * np.ones(N), drag_max * np.ones(N), [200.0]])
    z0 = np.clip(z0, lb, ub)  # fmincon moves an infeasible x0 into the bounds too

    def constraints(z):
        x, y, u, v = listing_b6_states(z, N, A, h, u_max, w_max, beta_deg)
        return np.array([y[-1] - B[1], x[-1] - B[0], u[-1], v[-1]])

    tic = time.perf_counter()
    res = minimize(lambda z: z[-1], z0, method="SLSQP", bounds=list(zip(lb, ub)),
                   jac=lambda z: np.eye(1, len(z), len(z) - 1).ravel(),
                   constraints=[{"type": "eq", "fun": constraints}],
                   # an absolute forward-difference step (SciPy's default before 1.16): from Listing B.4's
                   # guess, SciPy 1.17's relative step stalls at once ("positive directional derivative")
                   options={"maxiter": maxiter, "ftol": 1e-10, "eps": 1.49e-8})
    solve_s = time.perf_counter() - tic
    viol = float(np.max(np.abs(constraints(res.x))))
    return {"t_f": float(res.x[-1]), "success": bool(res.success) and viol < 1e-4, "iterations": int(res.nit),
            "solve_s": solve_s, "build_s": 0.0, "max_violation": viol, "message": str(res.message)}


def thesis_port(scenario) -> dict:
    stream, bars, wind, boat = _sailboat_on_a_stream(scenario)
    if boat.sail_half_range_deg != 90.0:
        raise ValueError("the thesis port has Listing B.4's sail bounds, beta +- 90 deg")
    out = solve_thesis_port(N=scenario.ocp.nodes, A=scenario.start, B=scenario.goal, h=stream.width,
                            u_max=stream.u_max, w_max=wind.speed, beta_deg=math.degrees(wind.direction),
                            drag_max=boat.drag_max)
    out["note"] = "Listing B.6's dynamics: no sandbars" if bars else "Listing B.6's dynamics"
    return out


def rockit_peer(scenario) -> dict:
    """The scenario's OCP in rockit (:func:`.rockit_ocp.rockit_sailboat`): from the first rockit call
    to the end of its first solve."""
    from .rockit_ocp import rockit_sailboat

    stream, bars, wind, boat = _sailboat_on_a_stream(scenario)
    params = {"width": stream.width, "u_max": stream.u_max,
              "sandbars": [{k: getattr(b, k) for k in ("xc", "yc", "sigma_x", "sigma_y", "u_max")} for b in bars],
              "wind_speed": wind.speed, "wind_direction": wind.direction,
              "sail_half_range": math.radians(boat.sail_half_range_deg), "drag_max": boat.drag_max,
              "start": list(scenario.start), "goal": list(scenario.goal)}
    return dict(rockit_sailboat(params, scenario.ocp.nodes), iterations=0)


#: name -> (function, whether it must run in a fresh process)
PEERS = {"thesis_port": (thesis_port, False), "rockit": (rockit_peer, True)}
