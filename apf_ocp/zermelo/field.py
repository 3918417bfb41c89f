"""The time-to-go field of a scenario: the minimum time T(x, y) [s] to reach the goal
from every point of a grid, from the same model as every method (its current Function),
as a CasADi interpolant with exact gradient.

``time_to_go(scenario)`` solves Zermelo's HJB equation on a grid (:mod:`apf_ocp.zermelo.hjb`)
and returns a :class:`TimeToGo`.  It has ``at`` (T as a CasADi Function of the
position: a potential, a terminal cost, code-generatable), ``characteristic_path`` (the
optimal path from a start, following -grad T) and ``plot``.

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
from ..world.fields import ScaledField
from ..world.gridded import grid_fields
from .hjb import UNREACHABLE, ZermeloGrid, interpolate, solve_zermelo
from ..world.splines import spline_function
from .grid import default_bounds, grid_spacing
from ..world.vehicles import HeadingBoat, Motorboat, Sailboat

#: headings tried per step of the characteristic path
PATH_HEADINGS = 360


@dataclass(eq=False)
class TimeToGo:
    """T on a grid: ``x`` (nx,), ``y`` (ny,) [m], ``values`` (ny, nx) [s] (``inf`` where
    the goal cannot be reached), the boat's ``speed`` [m/s], the ``goal``, and ``info``
    (the solver's sweeps and its time [s])."""
    x: np.ndarray
    y: np.ndarray
    values: np.ndarray
    speed: float
    goal: tuple
    current: object = field(repr=False, default=None)  # the CasADi Function r -> (u, v) it was solved in
    speed_function: object = field(repr=False, default=None)  # heading [rad] -> speed [m/s], or None: ``speed``
    islands: tuple = ()  # the scenario's islands (the path never enters one)
    info: dict = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def resolution(self) -> float:
        return float(min(self.x[1] - self.x[0], self.y[1] - self.y[0]))

    def at(self) -> ca.Function:
        """``T(r) -> t`` [s]: the cubic B-spline through the grid values (exact gradient and
        Hessian; unreachable nodes are capped at 1.5 times the largest reachable time)."""
        if "at" not in self._cache:
            finite = np.isfinite(self.values)
            cap = 1.5 * float(self.values[finite].max()) if finite.any() else 1.0
            values = np.where(finite, self.values, cap).T  # axes (x, y)
            spline = spline_function("time_to_go", [self.x, self.y], [values])
            r = ca.SX.sym("r", 2)
            # off the box the spline is 0 (the goal's value): continue T from the border instead,
            # at the boat's speed, so T keeps rising away from the goal
            inside = ca.vertcat(ca.fmin(ca.fmax(r[0], float(self.x[0])), float(self.x[-1])),
                                ca.fmin(ca.fmax(r[1], float(self.y[0])), float(self.y[-1])))
            eps = 0.1 * self.resolution  # smooth across the border (a goal may lie on it, as on a bank)
            beyond = ca.sqrt(ca.sumsqr(r - inside) + eps ** 2) - eps
            self._cache["at"] = ca.Function("T", [r], [spline(inside) + beyond / self.speed], ["r"], ["T"])
        return self._cache["at"]

    def __call__(self, x, y) -> float:
        """T at one point [s] (the interpolant)."""
        return float(self.at()(ca.vertcat(float(x), float(y))))

    def characteristic_path(self, start, steps_per_cell: int = 4, t_max: float | None = None):
        """(t [s], positions (n, 2) [m]): the path from ``start`` that follows the field's
        descent to the goal, until the goal is within one cell; the last step goes
        straight to it.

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
        grid = np.where(np.isfinite(self.values), self.values, UNREACHABLE)
        theta = np.linspace(0.0, 2 * math.pi, PATH_HEADINGS, endpoint=False)
        heads = np.column_stack([np.cos(theta), np.sin(theta)])
        V = self.speed + 0.0 * theta if self.speed_function is None else np.asarray(self.speed_function(theta), float)
        umax = float(np.max(np.hypot(*self._current_grid())))
        dt = h / steps_per_cell / (float(V.max()) + umax)
        t_max = t_max if t_max is not None else 10.0 * self(start[0], start[1]) + 10.0 * dt
        flow = lambda q: np.asarray(self.current(q)).ravel()  # noqa: E731
        p, t = np.asarray(start, float), 0.0
        ts, ps = [0.0], [p.copy()]
        reached = True
        while np.linalg.norm(p - goal) > h:
            g = flow(p) + V[:, None] * heads  # the ground velocity of each heading (k, 2)
            speed = np.hypot(g[:, 0], g[:, 1]) + 1e-300
            ahead = p + g * (h / speed)[:, None]
            score = interpolate(grid, self.x[0], self.y[0], hx, hy, ahead[:, 0], ahead[:, 1]) + h / speed
            score = np.where(self._in_island(p + dt * g), np.inf, score)
            k = int(np.argmin(score))
            if t >= t_max or not score[k] < UNREACHABLE / 2:
                reached = False
                break
            w = V[k] * heads[k]  # the velocity through the water, held over the step
            k1 = flow(p) + w
            k2 = flow(p + 0.5 * dt * k1) + w
            k3 = flow(p + 0.5 * dt * k2) + w
            k4 = flow(p + dt * k3) + w
            p = p + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += dt
            ts.append(t)
            ps.append(p.copy())
        # the last piece: straight to the goal in the local current (uniform-current Zermelo)
        d = goal - p
        c = flow(p)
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

    def _current_grid(self):
        X, Y = np.meshgrid(self.x, self.y)
        uv = np.asarray(self.current.map(X.size)(np.vstack([X.ravel(), Y.ravel()])))
        return uv[0].reshape(X.shape), uv[1].reshape(X.shape)

    def plot(self, ax=None, start=None, levels: int = 20):
        """Contours of T and the optimal heading field; the characteristic path from
        ``start`` when given.  Returns the matplotlib Figure."""
        import matplotlib.pyplot as plt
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


def sustained_speed(scenario):
    """(V, V(heading) or None): the speed through the water [m/s] the field assumes.

    - the heading boat: its own speed;
    - the motorboat: the mean speed of a rest-to-rest bang-bang crossing of the
      start-goal distance d at full thrust a, sqrt(a d) / 2;
    - the sailboat: the same with a(heading) its best acceleration along the heading,
      from the push circle (radius R = W/2 about c = W/2 (cos beta, sin beta)) and the
      drag D along -y: R + c . e + D max(0, -e_y); V is then its value from the start
      towards the goal.
    Approximations (these boats have no speed bound): docs/time_to_go.md measures them."""
    vehicle = scenario.vehicle
    d = math.hypot(scenario.goal[0] - scenario.start[0], scenario.goal[1] - scenario.start[1])
    if isinstance(vehicle, HeadingBoat):
        return float(vehicle.speed), None
    if isinstance(vehicle, Motorboat) and math.isfinite(vehicle.accel_max):
        return 0.5 * math.sqrt(vehicle.accel_max * d), None
    if isinstance(vehicle, Sailboat) and scenario.wind is not None and scenario.wind.varies:
        raise ScenarioError("the time-to-go field assumes a steady, uniform wind; this one varies", "wind",
                            scenario.source)
    if isinstance(vehicle, Sailboat) and scenario.wind is not None and scenario.wind.speed > 0:
        W, beta, D = scenario.wind.speed, scenario.wind.direction, vehicle.drag_max

        def speed(theta):
            theta = np.asarray(theta, float)
            accel = 0.5 * W * (1.0 + np.cos(theta - beta)) + D * np.maximum(0.0, -np.sin(theta))
            return 0.5 * np.sqrt(np.maximum(accel, 0.0) * d)
        heading = math.atan2(scenario.goal[1] - scenario.start[1], scenario.goal[0] - scenario.start[0])
        return float(speed(heading)), speed
    raise ScenarioError("the time-to-go field covers the heading boat, the motorboat with bounded thrust and the "
                        f"sailboat in wind, not this {vehicle.kind}", "vehicle.type", scenario.source)


def believed_current(scenario, knowledge_scale: float = 1.0) -> ca.Function:
    """r -> (u, v) at t = 0: the guidance's model of the current (the planner's field, scaled)."""
    base = scenario.planner_current if scenario.planner_current is not None else scenario.current
    field_ = base if knowledge_scale == 1.0 else ScaledField(base, knowledge_scale)
    r, t = ca.SX.sym("r", 2), ca.SX.sym("t")
    uv = ca.vertcat(*field_.velocity(r[0], r[1], t))
    if ca.depends_on(uv, t):
        raise ScenarioError("the time-to-go field is computed for a steady current; this one changes in time",
                            "planner.stream" if scenario.planner_current is not None else "stream", scenario.source)
    return ca.Function("current", [r], [ca.substitute(uv, t, 0.0)], ["r"], ["uv"])


def obstacle_cost(scenario, X, Y) -> np.ndarray | None:
    """The running cost 1 + sum of the guidance obstacles' potentials at the nodes (None
    without obstacles): with it T is the least integral of (1 + phi_obstacles) dt, a
    value function, so the obstacles shape it without making local minima."""
    if not scenario.obstacles:
        return None
    r, goal = ca.SX.sym("r", 2), ca.DM(scenario.goal)
    phi = sum(o.value(r, goal) for o in scenario.obstacles)
    f = ca.Function("phi_obstacles", [r], [phi]).map(X.size)
    values = np.asarray(f(np.vstack([X.ravel(), Y.ravel()]))).reshape(X.shape)
    return 1.0 + np.clip(np.nan_to_num(values, nan=1e6, posinf=1e6), 0.0, 1e6)


def time_to_go(scenario, resolution: float | None = None, bounds=None, tol: float = 1e-7,
               knowledge_scale: float = 1.0, speed: float | None = None) -> TimeToGo:
    """The :class:`TimeToGo` of ``scenario`` on a grid of spacing ``resolution`` [m]
    (default: ``time_to_go.resolution``, or chosen by :func:`grid_spacing`) over ``bounds`` (x0, x1, y0, y1)
    [m] (default: :func:`default_bounds`), in the current the guidance believes
    (``knowledge_scale`` of the planner's field), with the scenario's guidance obstacles
    as a running cost (:func:`obstacle_cost`) and its islands blocked.  ``speed``
    [m/s] replaces the vehicle's :func:`sustained_speed` (one speed, every heading)."""
    if speed is None:
        speed, speed_function = sustained_speed(scenario)
    else:
        speed, speed_function = number(speed, "speed", positive=True), None
    current = believed_current(scenario, knowledge_scale)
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
    uv = np.asarray(current.map(X.size)(np.vstack([X.ravel(), Y.ravel()])))
    blocked = np.zeros(X.shape, bool)
    for island in scenario.islands:  # Island.level on the whole grid at once: < 1 inside
        blocked |= island.level(np.stack([X, Y], axis=-1)) < 1.0
    grid = ZermeloGrid(xs, ys, uv[0].reshape(X.shape), uv[1].reshape(X.shape), speed_function or speed,
                       (gx, gy), blocked, obstacle_cost(scenario, X, Y))
    tic = time.perf_counter()
    T, info = solve_zermelo(grid, tol=tol)
    info["solve_s"] = time.perf_counter() - tic
    if not info["converged"]:
        raise ScenarioError(f"the time-to-go sweeps did not settle in {info['sweeps']} sweeps (last change "
                            f"{info['change']:.3g} s): try another resolution", "resolution", scenario.source)
    T = np.where(T >= UNREACHABLE / 2, np.inf, T)
    return TimeToGo(xs, ys, T, speed, (gx, gy), current=current, speed_function=speed_function,
                    islands=tuple(scenario.islands), info=info)


def cached_time_to_go(scenario, resolution: float | None = None, bounds=None,
                      knowledge_scale: float = 1.0, speed: float | None = None, disk: bool = True,
                      compute: bool = True) -> TimeToGo | None:
    """:func:`time_to_go`, computed once per scenario object, resolution, bounds, knowledge and
    speed; and with ``disk``, kept in ``cache_root()/time_to_go`` under a sha256 of the resolved
    scenario, those arguments, the package version and the package's code, so another
    run (a sweep's worker, the next CLI call) loads it instead of solving again.  With
    ``compute = False``, None unless the field is already in memory or on disk."""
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
            info = json.loads(str(data["info"]))
    except (OSError, KeyError, ValueError):
        return None
    resolution, bounds, knowledge_scale, speed = key
    if speed is None:
        speed, speed_function = sustained_speed(scenario)
    else:
        speed_function = None
    info["loaded_from"] = path
    return TimeToGo(xs, ys, T, speed, tuple(float(g) for g in scenario.goal),
                    current=believed_current(scenario, knowledge_scale), speed_function=speed_function,
                    islands=tuple(scenario.islands), info=info)


def _save(path, field_) -> None:
    """Written to a temporary file and renamed: a reader never sees half a field."""
    import os
    import tempfile
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".npz")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, x=field_.x, y=field_.y, values=field_.values,
                     info=json.dumps({k: v for k, v in field_.info.items() if isinstance(v, (int, float, str, bool))}))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError:  # a read-only home: the field is still cached in memory
        pass
