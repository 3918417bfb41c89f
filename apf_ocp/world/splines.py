"""Tensor-product cubic B-splines through gridded samples, as CasADi Functions that SX
graphs call as one node (never inlined) and that generate C: the gridded currents
(:mod:`apf_ocp.world.gridded`) and the time-to-go field (:mod:`apf_ocp.time_to_go`) use them.

The spline interpolates the samples with not-a-knot ends; it is C2, so gradients and
Hessians exist everywhere and are exact derivatives of the interpolant.  The samples are
first continued three points past each border by the cubic through the last four, so
the spline and its derivatives go on smoothly where an RK4 stage or a line search
steps just over the border.  The coefficients come from one collocation solve per axis
(the problem is separable).  ``"linear"`` is CasADi's (bi/tri)linear interpolant.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

#: the interpolation choices
METHODS = ("bspline", "linear")
#: the B-spline's degree in every dimension (cubic: C2, so Hessians exist)
DEGREE = 3


def spline_function(name: str, grid, components, method: str = "bspline") -> ca.Function:
    """``name(point) -> values`` (len(components) outputs stacked): the spline through each
    array of ``components`` (shaped as the grid, axes in the order of ``grid``).  A
    component that is all zero stays exactly 0 (and costs nothing)."""
    grid = [np.asarray(a, float) for a in grid]
    nonzero = [i for i, v in enumerate(components) if np.any(v)]
    point = ca.MX.sym("point", len(grid))
    parts = ca.MX.zeros(0, 1)
    if nonzero and method == "bspline":
        padded = [pad_axis(axis) for axis in grid]
        coeffs = np.stack([spline_coefficients(padded, pad_values(components[i], grid)) for i in nonzero])
        knots = [list(not_a_knot(axis)) for axis in padded]
        parts = ca.bspline(point, ca.DM(coeffs.ravel(order="F")), knots, [DEGREE] * len(grid), len(nonzero), {})
    elif nonzero:
        table = np.stack([np.asarray(components[i], float) for i in nonzero], axis=0).ravel(order="F")
        parts = ca.interpolant(f"{name}_linear", "linear", grid, table)(point)  # m outputs, fastest
    out = [ca.MX(0.0)] * len(components)
    for k, i in enumerate(nonzero):
        out[i] = parts[k]
    # its own Function (never inlined), so SX graphs call it and its derivatives as one node
    return ca.Function(name, [point], [ca.vertcat(*out)], ["point"], ["values"], {"never_inline": True})


#: grid points added past each end of every axis, extrapolated by the end cubic
PAD = 3


def pad_axis(axis, pad: int = PAD) -> np.ndarray:
    """The axis continued by ``pad`` points at each end, at the end spacing."""
    a = np.asarray(axis, float)
    lo, hi = a[0] - (a[1] - a[0]) * np.arange(pad, 0, -1), a[-1] + (a[-1] - a[-2]) * np.arange(1, pad + 1)
    return np.concatenate([lo, a, hi])


def _extrapolate(points, values, at):
    """The cubic through (points, values) (4 of them, along axis 0) at ``at`` (Lagrange)."""
    out = 0.0
    for i in range(4):
        weight = np.prod([(at - points[j]) / (points[i] - points[j]) for j in range(4) if j != i])
        out = out + weight * values[i]
    return out


def pad_values(values, grid, pad: int = PAD) -> np.ndarray:
    """The samples continued past each end of every axis of ``grid`` by the cubic through
    its last four points, at the padded coordinates of :func:`pad_axis` (so the padded
    spline matches the data's end behaviour, C2 across the border)."""
    v = np.asarray(values, float)
    for axis, points in enumerate(grid):
        w = np.moveaxis(v, axis, 0)
        a = np.asarray(points, float)
        if len(a) < 4:  # too short for a cubic: repeat the end
            lo, hi = np.repeat(w[:1], pad, 0), np.repeat(w[-1:], pad, 0)
        else:
            padded = pad_axis(a, pad)
            lo = np.stack([_extrapolate(a[:4], w[:4], at) for at in padded[:pad]])
            hi = np.stack([_extrapolate(a[-4:], w[-4:], at) for at in padded[-pad:]])
        v = np.moveaxis(np.concatenate([lo, w, hi]), 0, axis)
    return v


def not_a_knot(axis, degree: int = DEGREE) -> np.ndarray:
    """The knot vector of the cubic spline that interpolates at the grid points with
    "not-a-knot" ends: the end points repeated degree + 1 times, the grid points
    inside except the second and the second to last (so there are as many basis
    functions as points)."""
    a = np.asarray(axis, float)
    return np.concatenate([[a[0]] * (degree + 1), a[2:-2], [a[-1]] * (degree + 1)])


def basis_matrix(knots, x, degree: int = DEGREE) -> np.ndarray:
    """B[i, j] = B_j(x_i), the B-spline basis at the points x (Cox-de Boor recursion)."""
    t, x = np.asarray(knots, float), np.asarray(x, float)
    B = ((t[:-1][None, :] <= x[:, None]) & (x[:, None] < t[1:][None, :])).astype(float)
    last = np.nonzero(t[1:] > t[:-1])[0][-1]  # the right end belongs to the last interval
    B[x == t[-1]] = 0.0
    B[x == t[-1], last] = 1.0
    for d in range(1, degree + 1):
        nxt = np.zeros((len(x), B.shape[1] - 1))
        for j in range(B.shape[1] - 1):
            if t[j + d] > t[j]:
                nxt[:, j] += (x - t[j]) / (t[j + d] - t[j]) * B[:, j]
            if t[j + d + 1] > t[j + 1]:
                nxt[:, j] += (t[j + d + 1] - x) / (t[j + d + 1] - t[j + 1]) * B[:, j + 1]
        B = nxt
    return B


def banded_solve(A, B) -> np.ndarray:
    """X with A X = B, A (n, n) banded (a collocation matrix), B (n, m): Gaussian elimination
    without pivoting, row by row within the band, each step vectorised over B's m columns.
    B-spline collocation matrices at sites that interlace the knots (Schoenberg-Whitney) are
    totally positive, for which elimination without pivoting is stable (de Boor, A Practical
    Guide to Splines, ch. XIII).  Not LAPACK: a multithreaded BLAS took 0.2 s for this
    200 x 200 solve on a busy two-core machine (its threads wait for a core), this takes 2 ms."""
    U, X = np.array(A, float), np.array(B, float)
    n = U.shape[0]
    rows, cols = np.nonzero(U)
    lower, upper = int(np.max(rows - cols, initial=0)), int(np.max(cols - rows, initial=0))
    for k in range(n):
        pivot = U[k, k]
        if pivot == 0.0:
            raise np.linalg.LinAlgError("a zero pivot in the collocation matrix")
        end = min(n, k + upper + 1)
        for i in range(k + 1, min(n, k + lower + 1)):
            factor = U[i, k] / pivot
            if factor != 0.0:
                U[i, k:end] -= factor * U[k, k:end]
                X[i] -= factor * X[k]
    for k in range(n - 1, -1, -1):
        end = min(n, k + upper + 1)
        X[k] = (X[k] - U[k, k + 1:end] @ X[k + 1:end]) / U[k, k]
    return X


def spline_coefficients(grid, values) -> np.ndarray:
    """The tensor-product cubic B-spline through ``values`` (shape of the grid, axes in
    the grid's order): one collocation solve per axis (the problem is separable;
    :func:`banded_solve`), so a (61, 26, 51) grid takes milliseconds, not the seconds of
    a general sparse fit."""
    c = np.asarray(values, float)
    for axis, points in enumerate(grid):
        A = basis_matrix(not_a_knot(points), points)
        moved = np.moveaxis(c, axis, 0)
        c = np.moveaxis(banded_solve(A, moved.reshape(len(points), -1)).reshape(moved.shape), 0, axis)
    return c
