"""Gridded currents and winds: velocity samples on an (x, y) or (time, y, x) grid,
interpolated by CasADi so that the field keeps exact derivatives.

A :class:`GridField` is a :class:`~apf_ocp.world.fields.Field` like the analytic ones:
``velocity(x, y, t)`` returns CasADi expressions, here of a
``casadi.interpolant``.  The default ``"bspline"`` interpolant is a cubic
B-spline through the samples: C2, so the APF's gradient and the continuous law's
Hessian exist everywhere and are exact derivatives of the interpolated field;
``"linear"`` is piecewise (bi/tri)linear: faster to build, but its Hessian is 0
almost everywhere and its Jacobian jumps at grid lines (docs/flows.md).  Both
evaluate inside SX graphs and generate C.

Outside its knots CasADi's B-spline returns 0 without a word (the linear
interpolant extrapolates its border cells), so the grid's extent is explicit here: a start or goal outside it is bad input, a run whose
path leaves it ends with status ``left_grid`` (``outside = "stop"``, the
default), or the inputs are clamped to the grid (``outside = "clamp"``: the
field is continued by its values on the border).

:func:`read_grid` reads a NetCDF (or any xarray-readable) file; it needs the
optional extra ``[data]``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import ScenarioError
from .fields import Field
from .splines import METHODS, spline_function

OUTSIDE = ("stop", "clamp")
#: how far [m, s] beyond the grid still counts as on it (rounding of a path on the border)
EDGE_TOL = 1e-9
#: CF-style names tried in order when the file does not say
U_NAMES = ("u", "uo", "water_u", "eastward_sea_water_velocity")
V_NAMES = ("v", "vo", "water_v", "northward_sea_water_velocity")
X_NAMES = ("x", "X")
Y_NAMES = ("y", "Y")
TIME_NAMES = ("time", "t")
SPEED_UNITS = {"m s-1": 1.0, "m/s": 1.0, "m s^-1": 1.0, "m.s-1": 1.0, "meter second-1": 1.0,
               "meters per second": 1.0, "metre second-1": 1.0, "cm s-1": 0.01, "cm/s": 0.01, "knot": 0.514444,
               "knots": 0.514444, "kt": 0.514444}
LENGTH_UNITS = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0, "km": 1000.0}
TIME_UNITS = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "min": 60.0, "minute": 60.0, "minutes": 60.0,
              "h": 3600.0, "hour": 3600.0, "hours": 3600.0, "day": 86400.0, "days": 86400.0}


@dataclass(frozen=True, eq=False)
class GridField(Field):
    """Velocity samples (u, v) [m/s] on a rectilinear grid.

    ``x`` (nx,) and ``y`` (ny,) [m] ascending; ``time`` (nt,) [s, mission time] or
    None for a steady field; ``u`` and ``v`` of shape (nt, ny, nx), or (ny, nx) when
    steady.  ``method`` is the interpolation ("bspline" or "linear"), ``outside``
    what happens beyond the grid ("stop" or "clamp"); ``label`` names the data in
    messages (the file), ``key`` the scenario key it came from.
    """
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    time: np.ndarray | None = None
    method: str = "bspline"
    outside: str = "stop"
    label: str = "<grid>"
    key: str = "stream.data"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        set_ = object.__setattr__
        if self.method not in METHODS:
            raise ScenarioError(f"unknown interpolation {self.method!r}; choose {' or '.join(METHODS)}",
                                self._key("interpolation"))
        if self.outside not in OUTSIDE:
            raise ScenarioError(f"unknown choice {self.outside!r}; choose {' or '.join(OUTSIDE)}", self._key("outside"))
        axes = [("x", self.x), ("y", self.y)] + ([("time", self.time)] if self.time is not None else [])
        shape = tuple(len(np.atleast_1d(a)) for _, a in reversed(axes))
        for name, values in axes:
            a = np.asarray(values, float).ravel()
            set_(self, name, a)
            least = 4 if self.method == "bspline" else 2
            if len(a) < least and not (name == "time" and len(a) == 1):
                raise ScenarioError(f"the {name} axis has {len(a)} point(s); {self.method} interpolation needs at "
                                    f"least {least}" + (' (or use interpolation = "linear")'
                                                        if self.method == "bspline" else ""), self.key)
            if not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
                raise ScenarioError(f"the {name} coordinate must be finite and strictly increasing", self.key)
        for name in ("u", "v"):
            a = np.asarray(getattr(self, name), float)
            if a.shape != shape:
                raise ScenarioError(f"{name} has shape {a.shape}, but the grid is {shape} "
                                    f"({', '.join(n for n, _ in reversed(axes))})", self.key)
            bad = ~np.isfinite(a)
            if bad.any():
                raise ScenarioError(f"{name} has {int(bad.sum())} missing or non-finite value(s) (land, fill "
                                    "values?): fill them before use", self.key)
            set_(self, name, a)
        if self.time is not None and len(self.time) == 1:  # one snapshot: a steady field
            set_(self, "u", self.u[0])
            set_(self, "v", self.v[0])
            set_(self, "time", None)

    def _key(self, name):
        return self.key.rsplit(".", 1)[0] + "." + name if "." in self.key else name

    @property
    def steady(self) -> bool:
        return self.time is None

    def extent(self) -> dict:
        """{"x": (lo, hi), "y": (lo, hi)[, "time": (lo, hi)]} [m, s]."""
        out = {"x": (float(self.x[0]), float(self.x[-1])), "y": (float(self.y[0]), float(self.y[-1]))}
        if self.time is not None:
            out["time"] = (float(self.time[0]), float(self.time[-1]))
        return out

    def describe_extent(self) -> str:
        e = self.extent()
        text = f"x in [{e['x'][0]:g}, {e['x'][1]:g}] m, y in [{e['y'][0]:g}, {e['y'][1]:g}] m"
        if "time" in e:
            text += f", t in [{e['time'][0]:g}, {e['time'][1]:g}] s"
        return text

    def outside_of(self, x: float, y: float, t: float = 0.0) -> str:
        """'' when (x, y, t) is on the grid, else which coordinate is off it (words)."""
        for name, value, axis in (("x", x, self.x), ("y", y, self.y), ("t", t, self.time)):
            if axis is not None and not (axis[0] - EDGE_TOL <= value <= axis[-1] + EDGE_TOL):
                return f"{name} = {value:g} is outside the data's [{axis[0]:g}, {axis[-1]:g}]"
        return ""

    def _interpolant(self) -> ca.Function:
        """One Function (x, y[, t]) -> (u, v), built once: both components in one call."""
        if "f" not in self._cache:
            grid = [self.x, self.y] + ([self.time] if self.time is not None else [])
            # samples are (time, y, x); the spline wants axis order (x, y, time)
            values = [a.T if a.ndim == 2 else np.transpose(a, (2, 1, 0)) for a in (self.u, self.v)]
            self._cache["f"] = spline_function("grid_uv", grid, values, self.method)
        return self._cache["f"]

    def velocity(self, x, y, t):
        point = [x, y] + ([t] if self.time is not None else [])
        if self.outside == "clamp":
            axes = [self.x, self.y] + ([self.time] if self.time is not None else [])
            point = [ca.fmin(ca.fmax(p, float(a[0])), float(a[-1])) for p, a in zip(point, axes)]
        uv = self._interpolant()(ca.vertcat(*point))
        return uv[0], uv[1]

    def fingerprint(self) -> dict:
        """What identifies the field (for export hashes): its grid and a digest of its values."""
        import hashlib
        digest = hashlib.sha256()
        for a in (self.x, self.y, self.u, self.v) + ((self.time,) if self.time is not None else ()):
            digest.update(np.ascontiguousarray(a, float).tobytes())
        return {"grid": self.describe_extent(), "shape": list(self.u.shape), "method": self.method,
                "outside": self.outside, "sha256": digest.hexdigest()}


def grid_fields(field_) -> list:
    """The GridFields inside a field (a sum, a scaled field, or the field itself)."""
    if isinstance(field_, GridField):
        return [field_]
    out = []
    for child in getattr(field_, "parts", ()) or ():
        out += grid_fields(child)
    base = getattr(field_, "base", None)
    if base is not None:
        out += grid_fields(base)
    return out


# ---------------------------------------------------------------- reading files


def _pick(names_available, given, defaults, what, key, label):
    if given:
        if given not in names_available:
            raise ScenarioError(f"{label} has no {what} {given!r}; it has {', '.join(sorted(names_available))}", key)
        return given
    for name in defaults:
        if name in names_available:
            return name
    raise ScenarioError(f"{label} has none of the {what} names {', '.join(defaults)}; name it with {key} "
                        f"(it has {', '.join(sorted(names_available)) or 'none'})", key)


def _unit_factor(attrs, table, what, key, label) -> float:
    units = str(attrs.get("units", "")).strip()
    if not units:
        return 1.0
    if what == "time" and " since " in units:  # CF: "hours since 2024-01-01"
        units = units.split(" since ")[0].strip()
    factor = table.get(units) if units in table else table.get(units.lower())
    if factor is None:
        hint = ("; geographic coordinates are not supported: project the data to metres first"
                if "degree" in units.lower() else "")
        raise ScenarioError(f"{label}: the {what} has units {units!r}, not one of {', '.join(sorted(table))}{hint}",
                            key)
    return factor


def read_grid(path, *, key="stream.data", variables=None, dims=None, interpolation="bspline",
              outside="stop", time_offset=0.0, base_dir=None) -> GridField:
    """A :class:`GridField` from a NetCDF file read with xarray.

    ``variables`` = [u, v] names (default the first of ``u``/``uo``/...), ``dims`` =
    [time, y, x] or [y, x] names (default ``time``/``y``/``x``); units are checked
    where the file gives them (velocities in m/s, cm/s or knots; lengths in m or km;
    time in s, min, h or days, also as CF's "hours since ...").  Mission time t is
    the data's time minus its first time, minus ``time_offset`` [s] (so a mission
    can start ``time_offset`` seconds into the data).  A relative ``path`` is taken
    from ``base_dir`` (the scenario file's folder).
    """
    try:
        import xarray as xr
    except ImportError:
        raise ScenarioError("reading gridded data needs xarray: pip install 'apf-ocp[data]'", key) from None
    prefix = key.rsplit(".", 1)[0]
    if isinstance(time_offset, bool) or not isinstance(time_offset, (int, float)) or not math.isfinite(time_offset):
        raise ScenarioError(f"must be a finite number of seconds, got {time_offset!r}", f"{prefix}.time_offset")
    path = os.fspath(path)
    if base_dir and not os.path.isabs(path):
        path = os.path.join(base_dir, path)
    label = path
    if not os.path.exists(path):
        raise ScenarioError(f"no such file: {path}", key)
    try:
        ds = xr.open_dataset(path, decode_times=False)
    except Exception as exc:  # a file xarray cannot read: say so, with its words
        raise ScenarioError(f"cannot read {path} as NetCDF: {str(exc).splitlines()[0] if str(exc) else exc}",
                            key) from None
    with ds:
        variables = list(variables) if variables else [None, None]
        if len(variables) != 2:
            raise ScenarioError("expected two names [u, v]", f"{prefix}.variables")
        u_name = _pick(ds.data_vars, variables[0], U_NAMES, "variable", f"{prefix}.variables", label)
        v_name = _pick(ds.data_vars, variables[1], V_NAMES, "variable", f"{prefix}.variables", label)
        dims = list(dims) if dims else None
        if dims is not None and len(dims) not in (2, 3):
            raise ScenarioError("expected [time, y, x] or [y, x]", f"{prefix}.dims")
        u = ds[u_name]
        have = list(u.dims)
        if dims is None:
            x_dim = _pick(have, None, X_NAMES, "dimension", f"{prefix}.dims", label)
            y_dim = _pick(have, None, Y_NAMES, "dimension", f"{prefix}.dims", label)
            t_dim = next((n for n in TIME_NAMES if n in have), None)
        else:
            t_dim = dims[0] if len(dims) == 3 else None
            y_dim, x_dim = dims[-2], dims[-1]
            for name in dims:
                if name not in have:
                    raise ScenarioError(f"{label}: {u_name} has no dimension {name!r} (it has {', '.join(have)})",
                                        f"{prefix}.dims")
        order = ([t_dim] if t_dim else []) + [y_dim, x_dim]
        arrays = []
        for name in (u_name, v_name):
            var = ds[name]
            extra = [d for d in var.dims if d not in order]
            for d in extra:
                if var.sizes[d] != 1:
                    raise ScenarioError(f"{label}: {name} has a dimension {d!r} of size {var.sizes[d]} besides "
                                        f"{', '.join(order)}; select one level first (e.g. the surface)", key)
            var = var.squeeze(extra) if extra else var
            if sorted(var.dims) != sorted(order):
                raise ScenarioError(f"{label}: {name} has dims {var.dims}, expected {tuple(order)}", key)
            factor = _unit_factor(var.attrs, SPEED_UNITS, f"velocity {name}", key, label)
            arrays.append(np.asarray(var.transpose(*order).values, float) * factor)

        def coordinate(dim, table, what):
            values = np.asarray(ds[dim].values if dim in ds.variables else np.arange(ds.sizes[dim]), float)
            attrs = ds[dim].attrs if dim in ds.variables else {}
            return values * _unit_factor(attrs, table, what, key, label)
        xs = coordinate(x_dim, LENGTH_UNITS, "x coordinate")
        ys = coordinate(y_dim, LENGTH_UNITS, "y coordinate")
        ts = coordinate(t_dim, TIME_UNITS, "time") if t_dim else None
    if ts is not None:
        ts = ts - ts[0] - float(time_offset)
    # a coordinate stored strictly descending (latitude-like) is flipped with its data; any other
    # order is left as it is, for GridField to reject
    if len(xs) > 1 and np.all(np.diff(xs) < 0):
        xs, arrays = xs[::-1], [np.flip(a, axis=-1) for a in arrays]
    if len(ys) > 1 and np.all(np.diff(ys) < 0):
        ys, arrays = ys[::-1], [np.flip(a, axis=-2) for a in arrays]
    return GridField(xs, ys, arrays[0], arrays[1], ts, method=interpolation, outside=outside, label=label, key=key)

