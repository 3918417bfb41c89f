"""Sample flow datasets on (time, y, x) grids, for gridded and time-varying currents.

Two fields, each an analytic formula (so tests can compare a grid with its source)
and a writer that samples it onto a CF-style NetCDF file (``u``, ``v`` in m s-1 on
dims ``(time, y, x)``, coordinates in m and s):

- :func:`double_gyre_velocity`: the time-dependent double gyre of Shadden, Lekien
  and Marsden (2005), a standard test of Lagrangian transport, scaled to a
  2 L x L basin [m] with peak speed ``speed`` [m/s] and period ``period`` [s];
- :func:`tidal_river_velocity`: the thesis's parabolic river (Eq. 3.1) whose
  current reverses with the semi-diurnal lunar tide M2, period 12.42 h.

Writing needs xarray and a NetCDF backend: the optional extra ``[data]``
(SciPy's NetCDF-3 writer is used, so no compiled NetCDF library is needed).
``python -m apf_ocp.world.datasets OUT_DIR`` writes both files (each well under 1 MB).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

#: the M2 tide's period [s]: 12.42 h
M2_PERIOD_S = 12.42 * 3600.0


def double_gyre_velocity(x, y, t, length=500.0, speed=1.0, epsilon=0.25, period=600.0):
    """(u, v) [m/s] of the double gyre at x in [0, 2 L], y in [0, L] [m], time t [s].

    Stream function psi = A sin(pi f(X, t)) sin(pi Y) in the unit coordinates
    X = x / L, Y = y / L, with f = eps sin(w t) X^2 + (1 - 2 eps sin(w t)) X and
    w = 2 pi / period; u = -d psi / dY, v = d psi / dX, scaled so that the
    steady gyre's peak speed is ``speed``.  Divergence-free by construction.
    """
    X, Y = np.asarray(x, float) / length, np.asarray(y, float) / length
    s = epsilon * np.sin(2.0 * math.pi * np.asarray(t, float) / period)
    f = s * X ** 2 + (1.0 - 2.0 * s) * X
    dfdx = 2.0 * s * X + (1.0 - 2.0 * s)
    u = -speed * np.sin(math.pi * f) * np.cos(math.pi * Y)
    v = speed * np.cos(math.pi * f) * np.sin(math.pi * Y) * dfdx
    return u, v


def tidal_river_velocity(x, y, t, width=200.0, u_max=1.5, period=M2_PERIOD_S):
    """(u, v) [m/s] of a parabolic river (Eq. 3.1) whose current reverses with the tide:
    u = u_max 4 y (h - y) / h^2 cos(2 pi t / period), v = 0 (x is along the river)."""
    y = np.asarray(y, float)
    u = u_max * 4.0 * y * (width - y) / width ** 2 * np.cos(2.0 * math.pi * np.asarray(t, float) / period)
    return u + 0.0 * np.asarray(x, float), np.zeros(np.broadcast(x, y, t).shape)


def sample(velocity, xs, ys, ts, attrs: dict):
    """An xarray Dataset of ``velocity(x, y, t)`` on the grid, as float32, dims (time, y, x)."""
    import xarray as xr

    T, Y, X = np.meshgrid(ts, ys, xs, indexing="ij")
    u, v = velocity(X, Y, T)
    coords = {"time": ("time", np.asarray(ts, float), {"units": "s", "long_name": "time since the start"}),
              "y": ("y", np.asarray(ys, float), {"units": "m", "long_name": "across the stream"}),
              "x": ("x", np.asarray(xs, float), {"units": "m", "long_name": "along the stream"})}
    data = {"u": (("time", "y", "x"), u.astype(np.float32), {"units": "m s-1", "long_name": "current, x"}),
            "v": (("time", "y", "x"), v.astype(np.float32), {"units": "m s-1", "long_name": "current, y"})}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def double_gyre_dataset():
    """The double gyre on a 20 m grid over 2 L x L = 1000 m x 500 m, every 60 s for an hour."""
    return sample(double_gyre_velocity, np.arange(0.0, 1000.0 + 1e-9, 20.0), np.arange(0.0, 500.0 + 1e-9, 20.0),
                  np.arange(0.0, 3600.0 + 1e-9, 60.0),
                  {"title": "time-dependent double gyre (Shadden et al. 2005), L = 500 m, 1 m/s, period 600 s",
                   "source": "apf_ocp.world.datasets.double_gyre_velocity", "Conventions": "CF-1.8"})


def tidal_river_dataset():
    """The tidal river, 200 m wide and 400 m long, on a 5 m x 20 m grid, every 15 min over one M2 period."""
    return sample(tidal_river_velocity, np.arange(0.0, 400.0 + 1e-9, 20.0), np.arange(0.0, 200.0 + 1e-9, 5.0),
                  np.linspace(0.0, M2_PERIOD_S, 51),
                  {"title": "parabolic river reversing with the M2 tide (12.42 h), 1.5 m/s at the centre line",
                   "source": "apf_ocp.world.datasets.tidal_river_velocity", "Conventions": "CF-1.8"})


def tidal_forecast_dataset(error=0.2, lag_s=1800.0):
    """A forecast of the tidal river that is ``error`` (20%) too strong and ``lag_s`` (30 min) late."""
    def forecast(x, y, t):
        u, v = tidal_river_velocity(x, y, np.asarray(t, float) - lag_s)
        return (1.0 + error) * u, v
    return sample(forecast, np.arange(0.0, 400.0 + 1e-9, 20.0), np.arange(0.0, 200.0 + 1e-9, 5.0),
                  np.linspace(0.0, M2_PERIOD_S, 51),
                  {"title": f"forecast of the tidal river: {100 * error:.0f}% too strong, {lag_s / 60:.0f} min late",
                   "source": "apf_ocp.world.datasets.tidal_forecast_dataset", "Conventions": "CF-1.8"})


#: the Table 3.1 stream's parameters: (width, u_max) and the sandbars (xc, yc, sigma_x, sigma_y, u_max)
TABLE_3_1 = (200.0, 10.0, ((80.0, 40.0, 20.0, 10.0, 2.0), (100.0, 90.0, 30.0, 15.0, 2.5),
                           (100.0, 140.0, 30.0, 10.0, 1.0)))


def table_3_1_velocity(x, y, t=0.0):
    """The Table 3.1 current (Eq. 3.1-3.4): the parabolic stream plus three sandbars, along +x."""
    (h, u_max, bars), x, y = TABLE_3_1, np.asarray(x, float), np.asarray(y, float)
    u = 4.0 * u_max * y * (h - y) / h ** 2
    for xc, yc, sx, sy, um in bars:
        u = u + um * np.exp(-((x - xc) ** 2 / (2 * sx ** 2) + (y - yc) ** 2 / (2 * sy ** 2)))
    return u, 0.0 * u


def table_3_1_dataset(spacing=2.0):
    """The Table 3.1 current sampled every ``spacing`` m over x in [-100, 400], y in [0, 200]: (y, x), steady."""
    import xarray as xr

    xs, ys = np.arange(-100.0, 400.0 + 1e-9, spacing), np.arange(0.0, 200.0 + 1e-9, spacing)
    Y, X = np.meshgrid(ys, xs, indexing="ij")
    u, v = table_3_1_velocity(X, Y)
    return xr.Dataset({"u": (("y", "x"), u.astype(np.float64), {"units": "m s-1"}),
                       "v": (("y", "x"), v.astype(np.float64), {"units": "m s-1"})},
                      coords={"y": ("y", ys, {"units": "m"}), "x": ("x", xs, {"units": "m"})},
                      attrs={"title": f"Stickney 2014 Table 3.1 current on a {spacing:g} m grid",
                             "source": "apf_ocp.world.datasets.table_3_1_velocity", "Conventions": "CF-1.8"})


#: the sample files and their makers
SAMPLES = {"double_gyre.nc": double_gyre_dataset, "tidal_river.nc": tidal_river_dataset,
           "tidal_river_forecast.nc": tidal_forecast_dataset, "table_3_1.nc": table_3_1_dataset}


def write_samples(out_dir) -> list:
    """Write the :data:`SAMPLES` into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in SAMPLES.items():
        path = out / name
        make().to_netcdf(path, engine="scipy")  # NetCDF-3: no compiled NetCDF library needed
        paths.append(path)
    return paths


if __name__ == "__main__":  # pragma: no cover
    for p in write_samples(sys.argv[1] if len(sys.argv) > 1 else "."):
        print(p, f"{p.stat().st_size / 1e3:.0f} kB")
