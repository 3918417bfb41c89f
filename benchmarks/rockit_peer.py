"""The Table 3.1 minimum-time crossing written in rockit (pip rockit-meco), as a
benchmark peer only: MultipleShooting, IPOPT, the same model, nodes and bounds.

Run as a script in a fresh process: prints one JSON line with build and solve
times (from the first rockit call to the end of its first solve).
"""
from __future__ import annotations

import json
import math
import sys
import time


def solve_rockit(nodes=30, substeps=1, t_guess=15.0):
    import casadi as ca
    from rockit import MultipleShooting, Ocp, FreeTime

    tic = time.perf_counter()  # imports apart, as for ours

    W, beta = 10.0, math.radians(130.0)
    h, u_max = 200.0, 10.0
    bars = [(80, 40, 20, 10, 2.0), (100, 90, 30, 15, 2.5), (100, 140, 30, 10, 1.0)]
    ocp = Ocp(T=FreeTime(t_guess))
    x, y, vx, vy = (ocp.state() for _ in range(4))
    theta, drag = ocp.control(), ocp.control()
    current = 4 * u_max * y * (h - y) / h ** 2
    for xc, yc, sx, sy, um in bars:
        current += um * ca.exp(-((x - xc) ** 2 / (2 * sx ** 2) + (y - yc) ** 2 / (2 * sy ** 2)))
    push = W * ca.cos(theta - beta)
    ocp.set_der(x, current + vx)
    ocp.set_der(y, vy)
    ocp.set_der(vx, push * ca.cos(theta))
    ocp.set_der(vy, push * ca.sin(theta) - drag)
    for s, v in ((x, 80.0), (y, 0.0), (vx, 0.0), (vy, 0.0)):
        ocp.subject_to(ocp.at_t0(s) == v)
    for s, v in ((x, 120.0), (y, 200.0), (vx, 0.0), (vy, 0.0)):
        ocp.subject_to(ocp.at_tf(s) == v)
    ocp.subject_to(beta - math.pi / 2 <= (theta <= beta + math.pi / 2))
    ocp.subject_to(0 <= (drag <= 2.0))
    ocp.subject_to(0 <= (y <= h))
    ocp.subject_to(ocp.T >= 1e-3)
    ocp.set_initial(x, 80 + 40 * ocp.t / t_guess)
    ocp.set_initial(y, 200 * ocp.t / t_guess)
    ocp.set_initial(theta, math.radians(130.0))
    ocp.add_objective(ocp.T)
    ocp.solver("ipopt", {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8}})
    ocp.method(MultipleShooting(N=nodes, M=substeps, intg="rk"))
    build = time.perf_counter() - tic
    tic2 = time.perf_counter()
    try:
        sol = ocp.solve()
        t_f = float(sol.value(ocp.T))
        ok = True
    except Exception as exc:  # rockit raises on a failed solve
        t_f, ok = float("nan"), False
        print(f"rockit: {exc}", file=sys.stderr)
    solve = time.perf_counter() - tic2
    return {"peer": "rockit", "nodes": nodes, "t_f": t_f, "success": ok, "build_s": build, "solve_s": solve,
            "total_s": build + solve}


if __name__ == "__main__":
    nodes = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    print(json.dumps(solve_rockit(nodes)))
