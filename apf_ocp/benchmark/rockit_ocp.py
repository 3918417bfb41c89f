"""The Table 3.1 sailboat's minimum-time OCP written in rockit (the ``rockit`` peer).

It imports nothing of apf_ocp, so benchmarks/rockit_sailboat.py loads this file by its path and
times a process that pays only for rockit, CasADi and NumPy; ``peers.rockit_peer`` calls it
in process.  The OCP: MultipleShooting, one RK4 step per interval, IPOPT at tol 1e-8; the
parabolic stream (Eq. 3.1) plus the Gaussian sandbars (Eq. 3.2-3.4) in the dynamics; Appendix
A's sailboat, its push W cos(theta - beta) along the sail angle theta and a drag on v_y;
rest to rest, 0 <= y <= h, a final time of at least 1 ms.
"""
from __future__ import annotations

import math
import time


def rockit_sailboat(params: dict, nodes: int) -> dict:
    """Solve the OCP of ``params``: width h [m], u_max [m/s], sandbars [{xc, yc, sigma_x, sigma_y,
    u_max}], wind_speed W [m/s], wind_direction beta [rad], sail_half_range [rad], drag_max [m/s^2],
    start, goal [m]; ``nodes`` intervals.  Returns {t_f [s] (nan when it fails), success, build_s,
    solve_s (from the first rockit call to the end of its build, then of its solve), note}."""
    import casadi as ca
    from rockit import FreeTime, MultipleShooting, Ocp

    tic = time.perf_counter()
    h, W, beta = params["width"], params["wind_speed"], params["wind_direction"]
    (ax, ay), (bx, by) = params["start"], params["goal"]
    t_guess = 15.0
    ocp = Ocp(T=FreeTime(t_guess))
    x, y, vx, vy = (ocp.state() for _ in range(4))
    theta, drag = ocp.control(), ocp.control()
    current = 4 * params["u_max"] * y * (h - y) / h ** 2
    for b in params["sandbars"]:
        current += b["u_max"] * ca.exp(-((x - b["xc"]) ** 2 / (2 * b["sigma_x"] ** 2)
                                         + (y - b["yc"]) ** 2 / (2 * b["sigma_y"] ** 2)))
    push = W * ca.cos(theta - beta)
    ocp.set_der(x, current + vx)
    ocp.set_der(y, vy)
    ocp.set_der(vx, push * ca.cos(theta))
    ocp.set_der(vy, push * ca.sin(theta) - drag)
    for s, v in ((x, ax), (y, ay), (vx, 0.0), (vy, 0.0)):
        ocp.subject_to(ocp.at_t0(s) == v)
    for s, v in ((x, bx), (y, by), (vx, 0.0), (vy, 0.0)):
        ocp.subject_to(ocp.at_tf(s) == v)
    half = params["sail_half_range"]
    ocp.subject_to(beta - half <= (theta <= beta + half))
    ocp.subject_to(0 <= (drag <= params["drag_max"]))
    ocp.subject_to(0 <= (y <= h))
    ocp.subject_to(ocp.T >= 1e-3)
    ocp.set_initial(x, ax + (bx - ax) * ocp.t / t_guess)
    ocp.set_initial(y, ay + (by - ay) * ocp.t / t_guess)
    ocp.set_initial(theta, beta)
    ocp.add_objective(ocp.T)
    ocp.solver("ipopt", {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8}})
    ocp.method(MultipleShooting(N=nodes, M=1, intg="rk"))
    build = time.perf_counter() - tic
    tic2 = time.perf_counter()
    try:
        sol = ocp.solve()
        t_f, ok, note = float(sol.value(ocp.T)), True, ""
    except Exception as exc:  # rockit raises on a failed solve
        t_f, ok, note = float("nan"), False, str(exc).splitlines()[0][:200]
    return {"t_f": t_f, "success": ok, "build_s": build, "solve_s": time.perf_counter() - tic2,
            "note": note or "rockit MultipleShooting, IPOPT, sandbars included"}


def params_from_toml(data: dict) -> dict:
    """:func:`rockit_sailboat`'s params from a scenario file's tables (tomllib), for the process
    that must not import apf_ocp: [stream] with its sandbars, [wind] and [vehicle] in the units
    of docs/scenarios.md (degrees), [mission]."""
    stream, wind, boat, mission = data["stream"], data["wind"], data["vehicle"], data["mission"]
    return {"width": float(stream["width"]), "u_max": float(stream["u_max"]),
            "sandbars": [{k: float(bar[k]) for k in ("xc", "yc", "sigma_x", "sigma_y", "u_max")}
                         for bar in stream.get("sandbars", [])],
            "wind_speed": float(wind["speed"]), "wind_direction": math.radians(float(wind["direction_deg"])),
            "sail_half_range": math.radians(float(boat["sail_half_range_deg"])), "drag_max": float(boat["drag_max"]),
            "start": [float(v) for v in mission["start"]], "goal": [float(v) for v in mission["goal"]]}
