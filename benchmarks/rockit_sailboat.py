"""The Table 3.1 sailboat's minimum-time OCP written in rockit alone: the peer process that
benchmarks/process_timing.py times against a whole ``apf-ocp solve`` process.

    python benchmarks/rockit_sailboat.py SCENARIO.toml NODES

It reads the scenario file with tomllib (no apf_ocp import, so the process pays only for
rockit, CasADi and NumPy), builds the OCP as ``apf_ocp.benchmark.peers.rockit_peer`` does
(MultipleShooting, one RK4 step per interval, IPOPT at tol 1e-8, the sandbars in the
dynamics, Appendix A's sailboat: push W cos(theta - beta) along the sail, drag on v_y),
solves it, and prints one JSON line: t_f [s] and whether IPOPT succeeded.
"""
from __future__ import annotations

import json
import math
import sys
import tomllib


def main(path: str, nodes: int) -> int:
    import casadi as ca
    from rockit import FreeTime, MultipleShooting, Ocp

    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    stream, wind, boat, mission = data["stream"], data["wind"], data["vehicle"], data["mission"]
    h, u_max = float(stream["width"]), float(stream["u_max"])
    W, beta = float(wind["speed"]), math.radians(float(wind["direction_deg"]))
    (ax, ay), (bx, by) = mission["start"], mission["goal"]
    t_guess = 15.0
    ocp = Ocp(T=FreeTime(t_guess))
    x, y, vx, vy = (ocp.state() for _ in range(4))
    theta, drag = ocp.control(), ocp.control()
    current = 4 * u_max * y * (h - y) / h ** 2  # Eq. 3.1
    for bar in stream.get("sandbars", []):  # Eq. 3.2-3.4
        current += bar["u_max"] * ca.exp(-((x - bar["xc"]) ** 2 / (2 * bar["sigma_x"] ** 2)
                                           + (y - bar["yc"]) ** 2 / (2 * bar["sigma_y"] ** 2)))
    push = W * ca.cos(theta - beta)
    ocp.set_der(x, current + vx)
    ocp.set_der(y, vy)
    ocp.set_der(vx, push * ca.cos(theta))
    ocp.set_der(vy, push * ca.sin(theta) - drag)
    for s, v in ((x, ax), (y, ay), (vx, 0.0), (vy, 0.0)):
        ocp.subject_to(ocp.at_t0(s) == v)
    for s, v in ((x, bx), (y, by), (vx, 0.0), (vy, 0.0)):
        ocp.subject_to(ocp.at_tf(s) == v)
    half = math.radians(float(boat.get("sail_half_range_deg", 90.0)))
    ocp.subject_to(beta - half <= (theta <= beta + half))
    ocp.subject_to(0 <= (drag <= float(boat.get("drag_max", 2.0))))
    ocp.subject_to(0 <= (y <= h))
    ocp.subject_to(ocp.T >= 1e-3)
    ocp.set_initial(x, ax + (bx - ax) * ocp.t / t_guess)
    ocp.set_initial(y, ay + (by - ay) * ocp.t / t_guess)
    ocp.set_initial(theta, beta)
    ocp.add_objective(ocp.T)
    ocp.solver("ipopt", {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8}})
    ocp.method(MultipleShooting(N=nodes, M=1, intg="rk"))
    try:
        sol = ocp.solve()
        out = {"t_f": float(sol.value(ocp.T)), "success": True}
    except Exception as exc:  # rockit raises on a failed solve
        out = {"t_f": float("nan"), "success": False, "error": str(exc).splitlines()[0][:200]}
    print(json.dumps(out))
    return 0 if out["success"] else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], int(sys.argv[2])))
