"""The time-to-go field of a scenario: the minimum time T(x, y) [s] to reach the goal
from every point of a grid, from the same model as every method (its current Function),
as a CasADi interpolant with exact gradient.

``time_to_go(scenario)`` solves Zermelo's HJB equation on a grid (:mod:`apf_ocp.zermelo.hjb`)
and returns a :class:`TimeToGo`.  It has ``at`` (T as a CasADi Function of the
position: a potential, a terminal cost, code-generatable), ``characteristic_path`` (the
optimal path from a start, following -grad T) and ``plot``.

In a current that changes in time it is T(x, y, t) from (x, y) at time t (:mod:`.unsteady`,
issue 24), with a time axis ``t`` and ``at_time`` T(r, t); ``at`` refuses it (steady readers).

Status (issue 13): the heading boat, the motorboat (a sustained-speed reduction) and the
sailboat (a heading-dependent one, 45% short of its OCP) in a steady current; a potential
(``apf.attractive = "time_to_go"``), the OCP's guess, the hybrid's terminal cost for both
dynamic boats (apf_ocp/guidance/terminal.py), and a cache on disk keyed by the scenario's
hash (:func:`cached_time_to_go`).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..world.domain import stopping
from ..checks import number
from ..errors import ScenarioError
from ..world.gridded import grid_fields
from .hjb import interpolate, solve_zermelo
from .problem import SWEEP_TOL, UNREACHABLE, ZermeloGrid
from .unsteady import UnsteadyGrid, solve_unsteady, time_spline
from ..world.splines import spline_function
from .grid import default_bounds, grid_spacing
from .inputs import believed_current, current_in_time, current_key, obstacle_cost, sustained_speed

#: headings tried per step of the characteristic path
PATH_HEADINGS = 360
#: the unsteady field's span: this many still-water crossings (start to goal at the field's speed)
SPAN_CROSSINGS = 3.0


@dataclass(eq=False)
class TimeToGo:
    """T on a grid: ``x`` (nx,), ``y`` (ny,) [m], ``values`` (ny, nx) [s] (``inf`` where
    the goal cannot be reached), the boat's ``speed`` [m/s], the ``goal``, and ``info``
    (the solver's sweeps and its time [s]).  In a current that changes in time, ``t``
    (nt,) [s] is the time axis and ``values`` (nt, ny, nx) T(x, y, t), the time to go
    starting at (x, y) at time t; ``current`` is then r, t -> (u, v)."""
    x: np.ndarray
    y: np.ndarray
    values: np.ndarray
    speed: float
    goal: tuple
    current: object = field(repr=False, default=None)  # the CasADi Function r -> (u, v) it was solved in
    speed_function: object = field(repr=False, default=None)  # heading [rad] -> speed [m/s], or None: ``speed``
    islands: tuple = ()  # the scenario's islands (the path never enters one)
    info: dict = field(default_factory=dict)
    t: np.ndarray | None = None  # the time axis [s] of an unsteady field (None: steady)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def steady(self) -> bool:
        return self.t is None

    @property
    def resolution(self) -> float:
        return float(min(self.x[1] - self.x[0], self.y[1] - self.y[0]))

    def at(self) -> ca.Function:
        """``T(r) -> t`` [s]: the cubic B-spline through the grid values (exact gradient and
        Hessian; unreachable nodes are capped at 1.5 times the largest reachable time).
        A steady field only: an unsteady one has :meth:`at_time`."""
        if not self.steady:
            raise ScenarioError("this time-to-go field changes in time (its current does): read it with at_time(), "
                                "T(r, t); the APF potential (apf.attractive) and C export need a steady current",
                                "stream")
        if "at" not in self._cache:
            finite = np.isfinite(self.values)
            cap = 1.5 * float(self.values[finite].max()) if finite.any() else 1.0
            values = np.where(finite, self.values, cap).T  # axes (x, y)
            spline = spline_function("time_to_go", [self.x, self.y], [values])
            r = ca.SX.sym("r", 2)
            # off the box the spline is 0 (the goal's value): continue T from the border instead,
            # at the boat's speed, so T keeps rising away from the goal
            inside, beyond = self._border(r)
            self._cache["at"] = ca.Function("T", [r], [spline(inside) + beyond / self.speed], ["r"], ["T"])
        return self._cache["at"]

    def _border(self, r):
        """(r clamped to the box, the smoothed distance beyond it [m])."""
        inside = ca.vertcat(ca.fmin(ca.fmax(r[0], float(self.x[0])), float(self.x[-1])),
                            ca.fmin(ca.fmax(r[1], float(self.y[0])), float(self.y[-1])))
        eps = 0.1 * self.resolution  # smooth across the border (a goal may lie on it, as on a bank)
        return inside, ca.sqrt(ca.sumsqr(r - inside) + eps ** 2) - eps

    def at_time(self) -> ca.Function:
        """``T(r, t) -> T`` [s]: for a steady field :meth:`at` (t ignored); for an unsteady one
        the B-spline cubic in (x, y) and linear in t through the slices (C2 in space, its t
        clamped to the axis: before it the first slice, past it the last), continued off the
        box as :meth:`at`."""
        if "at_time" not in self._cache:
            r, t = ca.SX.sym("r", 2), ca.SX.sym("t")
            if self.steady:
                value = self.at()(r)
            else:
                spline = time_spline(self.x, self.y, self.t, self.values)
                inside, beyond = self._border(r)
                tc = ca.fmin(ca.fmax(t, float(self.t[0])), float(self.t[-1]))
                value = spline(ca.vertcat(inside, tc)) + beyond / self.speed
            self._cache["at_time"] = ca.Function("T", [r, t], [value], ["r", "t"], ["T"])
        return self._cache["at_time"]

    def __call__(self, x, y, t: float | None = None) -> float:
        """T at one point [s] (the interpolant), at time ``t`` [s] (default: the axis's start)."""
        if self.steady:
            return float(self.at()(ca.vertcat(float(x), float(y))))
        return float(self.at_time()(ca.vertcat(float(x), float(y)), self.t[0] if t is None else float(t)))

    def characteristic_path(self, start, steps_per_cell: int = 4, t_max: float | None = None,
                            t0: float | None = None):
        """(t [s], positions (n, 2) [m]): the path from ``start`` that follows the field's
        descent to the goal, until the goal is within one cell; the last step goes
        straight to it.  An unsteady field is followed in time: the path starts at ``t0``
        [s] (default: the time axis's start; t is then measured from t0), each step reads the
        slices linearly interpolated at its time (the last slice past the axis) and the
        current at its time.

        Each step holds the heading that makes the grid's T (bilinear between its nodes, as
        the HJB scheme reads it) lowest one cell of travel ahead, and integrates
        dx/dt = U + V(heading) over a quarter cell (RK4).  Blocked nodes (islands) are
        unreachable, and a heading whose step ends in an island (``Island.level`` < 1) is
        never taken, so the path goes round the islands as T does; its duration is T(start)
        to the grid's error.  A path that can descend no further (the goal unreachable)
        ends there, without the straight leg."""
        goal = np.asarray(self.goal, float)
        h = self.resolution
        hx, hy = float(self.x[1] - self.x[0]), float(self.y[1] - self.y[0])
        t0 = (0.0 if self.steady else float(self.t[0])) if t0 is None else float(t0)
        grids = np.where(np.isfinite(self.values), self.values, UNREACHABLE)
        theta = np.linspace(0.0, 2 * math.pi, PATH_HEADINGS, endpoint=False)
        heads = np.column_stack([np.cos(theta), np.sin(theta)])
        V = self.speed + 0.0 * theta if self.speed_function is None else np.asarray(self.speed_function(theta), float)
        times = [0.0] if self.steady else np.linspace(self.t[0], self.t[-1], 9)
        umax = max(float(np.max(np.hypot(*self._current_grid(s)))) for s in times)
        dt = h / steps_per_cell / (float(V.max()) + umax)
        first = self(start[0], start[1]) if self.steady else self(start[0], start[1], t0)
        t_max = t_max if t_max is not None else 10.0 * first + 10.0 * dt
        if self.steady:
            flow = lambda q, s: np.asarray(self.current(q)).ravel()  # noqa: E731
            grid_at = lambda s: grids  # noqa: E731
        else:
            flow = lambda q, s: np.asarray(self.current(q, t0 + s)).ravel()  # noqa: E731
            grid_at = lambda s: self._slice_at(grids, t0 + s)  # noqa: E731
        p, t = np.asarray(start, float), 0.0
        ts, ps = [0.0], [p.copy()]
        reached = True
        while np.linalg.norm(p - goal) > h:
            g = flow(p, t) + V[:, None] * heads  # the ground velocity of each heading (k, 2)
            speed = np.hypot(g[:, 0], g[:, 1]) + 1e-300
            ahead = p + g * (h / speed)[:, None]
            score = interpolate(grid_at(t + h / float(np.median(speed))), self.x[0], self.y[0], hx, hy,
                                ahead[:, 0], ahead[:, 1]) + h / speed
            score = np.where(self._in_island(p + dt * g), np.inf, score)
            k = int(np.argmin(score))
            if t >= t_max or not score[k] < UNREACHABLE / 2:
                reached = False
                break
            w = V[k] * heads[k]  # the velocity through the water, held over the step
            k1 = flow(p, t) + w
            k2 = flow(p + 0.5 * dt * k1, t + 0.5 * dt) + w
            k3 = flow(p + 0.5 * dt * k2, t + 0.5 * dt) + w
            k4 = flow(p + dt * k3, t + dt) + w
            p = p + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += dt
            ts.append(t)
            ps.append(p.copy())
        # the last piece: straight to the goal in the local current (uniform-current Zermelo)
        d = goal - p
        c = flow(p, t)
        Vd = self.speed if self.speed_function is None else float(self.speed_function(math.atan2(d[1], d[0])))
        a2, b = Vd ** 2 - c @ c, d @ c
        if reached and a2 > 0:
            ts.append(t + (-b + math.sqrt(b * b + a2 * (d @ d))) / a2)
            ps.append(goal.copy())
        return np.array(ts), np.array(ps)

    def _in_island(self, points) -> np.ndarray:
        """Which of ``points`` (k, 2) [m] lie inside an island (level < 1)."""
        inside = np.zeros(len(points), bool)
        for island in self.islands:
            inside |= island.level(points) < 1.0
        return inside

    def _slice_at(self, grids, t):
        """The slices (nt, ny, nx) linearly interpolated at time ``t`` [s] (clamped to the axis)."""
        k = int(np.clip(np.searchsorted(self.t, t) - 1, 0, len(self.t) - 2))
        w = float(np.clip((t - self.t[k]) / (self.t[k + 1] - self.t[k]), 0.0, 1.0))
        return (1 - w) * grids[k] + w * grids[k + 1]

    def _current_grid(self, t: float = 0.0):
        X, Y = np.meshgrid(self.x, self.y)
        points = np.vstack([X.ravel(), Y.ravel()])
        uv = np.asarray(self.current.map(X.size)(points) if self.steady else self.current.map(X.size)(points, t))
        return uv[0].reshape(X.shape), uv[1].reshape(X.shape)

    def plot(self, ax=None, start=None, levels: int = 20):
        """Contours of T and the optimal heading field; the characteristic path from
        ``start`` when given.  Returns the matplotlib Figure."""
        import matplotlib.pyplot as plt
        if not self.steady:
            raise ScenarioError("plot draws a steady field; an unsteady one has a slice per time (values[k])", "stream")
        if ax is None:
            fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
        else:
            fig = ax.figure
        X, Y = np.meshgrid(self.x, self.y)
        shown = np.where(np.isfinite(self.values), self.values, np.nan)
        cs = ax.contourf(X, Y, shown, levels=levels, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="time to go T [s]")
        gy, gx = np.gradient(np.nan_to_num(shown, nan=np.nanmax(shown)), self.y, self.x)
        step = max(1, len(self.x) // 25)
        norm = np.hypot(gx, gy) + 1e-300
        ax.quiver(X[::step, ::step], Y[::step, ::step], -(gx / norm)[::step, ::step], -(gy / norm)[::step, ::step],
                  color="w", alpha=0.6, scale=40, label="optimal heading")
        ax.plot(*self.goal, "r*", ms=12, label="goal")
        if start is not None:
            _, path = self.characteristic_path(start)
            ax.plot(path[:, 0], path[:, 1], "k-", lw=1.5, label=f"characteristic from start (T = {self(*start):.2f} s)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        ax.legend(loc="best", fontsize=8)
        return fig


def time_to_go(scenario, resolution: float | None = None, bounds=None, tol: float = SWEEP_TOL,
               knowledge_scale: float = 1.0, speed: float | None = None,
               time_span: float | None = None) -> TimeToGo:
    """The :class:`TimeToGo` of ``scenario`` on a grid of spacing ``resolution`` [m]
    (default: ``time_to_go.resolution``, or chosen by :func:`grid_spacing`) over ``bounds`` (x0, x1, y0, y1)
    [m] (default: :func:`default_bounds`), in the current the guidance believes
    (``knowledge_scale`` of the planner's field), with the scenario's guidance obstacles
    as a running cost (:func:`obstacle_cost`) and its islands blocked.  ``speed``
    [m/s] replaces the vehicle's :func:`sustained_speed` (one speed, every heading).

    The sweeps stop when one changes no reachable T by more than ``tol`` (1 + max T).  A current
    that changes in time gives the unsteady field T(x, y, t) (:func:`.unsteady.solve_unsteady`) over
    t in [0, ``time_span``] [s] (default: SPAN_CROSSINGS start-to-goal crossings at the field's
    speed, net of the fastest current at the start and the goal, at least one)."""
    if speed is None:
        speed, speed_function = sustained_speed(scenario)
    else:
        speed, speed_function = number(speed, "speed", positive=True), None
    current, varies = current_in_time(scenario, knowledge_scale)
    x0, x1, y0, y1 = default_bounds(scenario) if bounds is None else (float(b) for b in bounds)
    for g in stopping(grid_fields(scenario.planner_current or scenario.current)):  # off the data the current is 0
        if bounds is None:
            x0, x1, y0, y1 = max(x0, g.x[0]), min(x1, g.x[-1]), max(y0, g.y[0]), min(y1, g.y[-1])
        elif x0 < g.x[0] or x1 > g.x[-1] or y0 < g.y[0] or y1 > g.y[-1]:
            raise ScenarioError(f"bounds {x0:g}..{x1:g} x {y0:g}..{y1:g} m reach past the gridded data "
                                f"{g.label}: {g.describe_extent()}", "bounds")
    if not (x1 > x0 and y1 > y0):
        raise ScenarioError(f"bounds must be (x0, x1, y0, y1) with x1 > x0 and y1 > y0, got {bounds}", "bounds")
    h = grid_spacing(scenario, (x0, x1, y0, y1), resolution)
    xs = np.linspace(x0, x1, int(round((x1 - x0) / h)) + 1)
    ys = np.linspace(y0, y1, int(round((y1 - y0) / h)) + 1)
    if len(xs) < 4 or len(ys) < 4:
        raise ScenarioError(f"resolution {h:g} m leaves fewer than 4 nodes along a side of the box", "resolution")
    gx, gy = scenario.goal
    if not (x0 <= gx <= x1 and y0 <= gy <= y1):
        raise ScenarioError(f"the goal ({gx:g}, {gy:g}) is outside the bounds {x0:g}..{x1:g} x {y0:g}..{y1:g} m",
                            "bounds")
    X, Y = np.meshgrid(xs, ys)
    mapped, points = current.map(X.size), np.vstack([X.ravel(), Y.ravel()])

    def current_at(t):
        uv = np.asarray(mapped(points, t))
        return uv[0].reshape(X.shape), uv[1].reshape(X.shape)
    blocked = np.zeros(X.shape, bool)
    for island in scenario.islands:  # Island.level on the whole grid at once: < 1 inside
        blocked |= island.level(np.stack([X, Y], axis=-1)) < 1.0
    cost = obstacle_cost(scenario, X, Y)
    tic = time.perf_counter()
    if varies:
        grid = UnsteadyGrid(xs, ys, current_at, speed_function or speed, (gx, gy), 0.0,
                            _span(scenario, current, speed, time_span), blocked, cost)
        t, T, info = solve_unsteady(grid, tol=tol)
    else:
        r, t = ca.SX.sym("r", 2), None
        current = ca.Function("current", [r], [current(r, 0.0)], ["r"], ["uv"])
        T, info = solve_zermelo(ZermeloGrid(xs, ys, *current_at(0.0), speed_function or speed, (gx, gy), blocked,
                                            cost), tol=tol)
    info["solve_s"] = time.perf_counter() - tic
    if not info["converged"]:
        raise ScenarioError(f"the time-to-go sweeps{' of the last slice' if varies else ''} did not settle in "
                            f"{info['sweeps']} sweeps (last change {info['change']:.3g} s): try another resolution",
                            "resolution", scenario.source)
    T = np.where(T >= UNREACHABLE / 2, np.inf, T)
    return TimeToGo(xs, ys, T, speed, (float(gx), float(gy)), current=current, speed_function=speed_function,
                    islands=tuple(scenario.islands), info=info, t=t)


def _span(scenario, current, speed, time_span) -> float:
    """The unsteady field's span [s] (:func:`time_to_go`)."""
    if time_span is None:
        d = math.hypot(scenario.goal[0] - scenario.start[0], scenario.goal[1] - scenario.start[1])
        drift = max(float(np.linalg.norm(np.asarray(current(ca.DM(p), 0.0)))) for p in (scenario.start, scenario.goal))
        time_span = SPAN_CROSSINGS * d / max(speed - drift, 0.25 * speed)
    return number(time_span, "time_span", positive=True)


def cached_time_to_go(scenario, resolution: float | None = None, bounds=None,
                      knowledge_scale: float = 1.0, speed: float | None = None, disk: bool = True,
                      compute: bool = True, unsteady: bool = False) -> TimeToGo | None:
    """:func:`time_to_go`, computed once per scenario object, resolution, bounds, knowledge and
    speed; and with ``disk``, kept in ``cache_root()/time_to_go`` under a sha256 of the resolved
    scenario, those arguments, the package version and the package's code, so another
    run (a sweep's worker, the next CLI call) loads it instead of solving again.  With
    ``compute = False``, None unless the field is already in memory or on disk.

    A current that changes in time needs ``unsteady = True`` (the caller reads T(r, t):
    the hybrid's terminal); otherwise it is bad input (the APF potential and the OCP's seed
    read a steady field), or None with ``compute = False``."""
    if not unsteady and current_in_time(scenario, knowledge_scale)[1]:
        if not compute:
            return None
        user = ('apf.attractive = "time_to_go" (the APF potential is steady)'
                if scenario.apf.attractive == "time_to_go" else "this use of the field")
        raise ScenarioError(f"{user} needs a steady current; this one changes in time (the hybrid's "
                            'hybrid.terminal = "time_to_go" reads the field T(x, y, t))', current_key(scenario),
                            scenario.source)
    cache = scenario.__dict__.setdefault("_time_to_go", {})
    key = (resolution, None if bounds is None else tuple(float(b) for b in bounds), float(knowledge_scale),
           None if speed is None else float(speed))
    if key not in cache:
        path = _disk_path(scenario, key) if disk else None
        field_ = _load(path, scenario, key) if path else None
        if field_ is None and not compute:
            return None
        if field_ is None:
            field_ = time_to_go(scenario, resolution, bounds, knowledge_scale=knowledge_scale, speed=speed)
            if path:
                _save(path, field_)
        cache[key] = field_
    return cache[key]


def _disk_path(scenario, key):
    import os
    from ..fingerprint import digest, source_digest, tree
    from ..resources import cache_root
    from ..version import __version__
    code = source_digest()  # any change to the package's code: a new field
    try:
        name = digest({"scenario": tree(scenario), "key": list(key), "version": __version__, "code": code})
    except (TypeError, ValueError):  # a part that cannot be described as data: no disk cache
        return None
    return os.path.join(cache_root(), "time_to_go", f"{name}.npz")


def _load(path, scenario, key):
    """The field saved at ``path`` (None when absent or unreadable)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            xs, ys, T = data["x"], data["y"], data["values"]
            t = data["t"] if "t" in data.files else None
            info = json.loads(str(data["info"]))
    except (OSError, KeyError, ValueError):
        return None
    resolution, bounds, knowledge_scale, speed = key
    if speed is None:
        speed, speed_function = sustained_speed(scenario)
    else:
        speed_function = None
    info["loaded_from"] = path
    current = current_in_time(scenario, knowledge_scale)[0] if t is not None else believed_current(scenario,
                                                                                                    knowledge_scale)
    return TimeToGo(xs, ys, T, speed, tuple(float(g) for g in scenario.goal), current=current,
                    speed_function=speed_function, islands=tuple(scenario.islands), info=info, t=t)


def _save(path, field_) -> None:
    """Written to a temporary file and renamed: a reader never sees half a field."""
    import os
    import tempfile
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".npz")
        with os.fdopen(fd, "wb") as fh:
            axis = {} if field_.t is None else {"t": field_.t}
            np.savez(fh, x=field_.x, y=field_.y, values=field_.values, **axis,
                     info=json.dumps({k: v for k, v in field_.info.items() if isinstance(v, (int, float, str, bool))}))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError:  # a read-only home: the field is still cached in memory
        pass
