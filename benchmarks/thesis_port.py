"""A port of the thesis's own OCP method, for benchmarking only.

Listings B.4-B.6: fmincon's SQP on a single-shooting transcription with
finite-difference derivatives.  Ported to scipy.optimize's SLSQP (also an SQP
method; with no Jacobian given it uses forward differences, as fmincon does by
default).  Decision vector z = [theta_1..N (deg), Dy_1..N, t_f]; objective t_f
(Listing B.5); equality constraints: the final position at B and the final
wind-driven velocity zero (Listing B.6); bounds as Listing B.4.  The dynamics
are Listing B.6's closed-form step (parabolic stream only, no sandbars).
"""
from __future__ import annotations

import time

import numpy as np


def listing_b6_states(z, N, A, h, u_max, w_max, beta_deg, dx=0.0):
    """Propagate Listing B.6's recursion; returns x, y, u_sw, v_sw (each N+1)."""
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
    """Solve Listings B.4-B.6 with SLSQP; returns dict(t_f, z, success, nit, nfev, solve_s, message)."""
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
                   options={"maxiter": maxiter, "ftol": 1e-10})
    solve_s = time.perf_counter() - tic
    viol = float(np.max(np.abs(constraints(res.x))))
    return {"t_f": float(res.x[-1]), "z": res.x, "success": bool(res.success) and viol < 1e-4,
            "nit": int(res.nit), "nfev": int(res.nfev), "solve_s": solve_s, "message": str(res.message),
            "max_violation": viol}


if __name__ == "__main__":
    out = solve_thesis_port()
    print({k: v for k, v in out.items() if k != "z"})
