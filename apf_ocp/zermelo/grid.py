"""The time-to-go field's grid: its box (:func:`default_bounds`) and its cell size
(:func:`grid_spacing`: ``time_to_go.resolution``, or chosen so that the river's width spans
at least WIDTH_CELLS cells and the narrowest water, :func:`narrowest_water`, spans
``time_to_go.cells_across`` cells, within ``time_to_go.max_cells`` nodes).  docs/time_to_go.md.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..checks import number
from ..errors import ScenarioError

#: cells along the longer side of the default grid (finer where the water is narrow: grid_spacing)
DEFAULT_CELLS = 200
#: points on each island's shore for the narrowest gap (narrowest_water)
SHORE_POINTS = 256
#: the default box in open water reaches this fraction of the start-goal distance beyond them
MARGIN = 0.5
#: ... and along a river at most this many widths beyond them (a long crossing keeps a box of its length)
RIVER_MARGIN_WIDTHS = 2.0
#: the least cells across a river's width (a long, narrow river gets them whatever its length)
WIDTH_CELLS = 25


def default_bounds(scenario) -> tuple:
    """(x0, x1, y0, y1) [m]: between the banks (a river), MARGIN of the start-goal distance
    beyond them along the river but at most RIVER_MARGIN_WIDTHS widths (and at least half a
    width); or a box about the start and the goal, MARGIN of their distance beyond each (open
    water)."""
    (ax_, ay), (bx, by) = scenario.start, scenario.goal
    distance = math.hypot(bx - ax_, by - ay)
    m = MARGIN * distance
    if scenario.width is not None:
        m = max(min(m, RIVER_MARGIN_WIDTHS * scenario.width), 0.5 * scenario.width)
        return min(ax_, bx) - m, max(ax_, bx) + m, 0.0, scenario.width
    return min(ax_, bx) - m, max(ax_, bx) + m, min(ay, by) - m, max(ay, by) + m


def narrowest_water(scenario) -> float | None:
    """The narrowest gap of water [m] the field must resolve: between the banks, between
    an island and each bank, between two islands (their shores sampled at SHORE_POINTS
    points); gaps an island closes (it touches a bank or another island) do not count.
    None in open water without islands."""
    gaps = [] if scenario.width is None else [scenario.width]
    a = np.linspace(0.0, 2 * math.pi, SHORE_POINTS, endpoint=False)
    circle = np.column_stack([np.cos(a), np.sin(a)])
    islands = scenario.islands
    shores = [np.asarray(i.center) + circle @ np.linalg.inv(i.matrix).T for i in islands]
    for k, shore in enumerate(shores):
        if scenario.width is not None:
            gaps += [shore[:, 1].min(), scenario.width - shore[:, 1].max()]
        for j in range(k + 1, len(shores)):
            if (islands[j].level(shore) < 1.0).any() or (islands[k].level(shores[j]) < 1.0).any():
                continue  # they overlap: no water between them
            gaps.append(np.sqrt(((shore[:, None, :] - shores[j][None, :, :]) ** 2).sum(-1)).min())
    gaps = [float(g) for g in gaps if g > 0]
    return min(gaps) if gaps else None


def grid_spacing(scenario, bounds, resolution: float | None = None) -> float:
    """The field's cell size [m] on ``bounds`` (x0, x1, y0, y1) [m]: ``resolution`` when
    given, else ``time_to_go.resolution``, else chosen: the longer side over
    DEFAULT_CELLS, at most a river's width over WIDTH_CELLS, finer where
    :func:`narrowest_water` is narrower than ``time_to_go.cells_across`` cells.  A grid of more than ``time_to_go.max_cells``
    nodes is bad input when the resolution was given, and coarsened to it (a warning)
    when chosen."""
    settings = scenario.time_to_go
    x0, x1, y0, y1 = bounds
    key = "resolution" if resolution is not None else "time_to_go.resolution"
    given = resolution if resolution is not None else (settings.resolution or None)
    if given is not None:
        h = number(given, key, positive=True)
    else:
        h = max(x1 - x0, y1 - y0) / DEFAULT_CELLS
        if scenario.width is not None:
            h = min(h, scenario.width / WIDTH_CELLS)
        gap = narrowest_water(scenario)
        if gap is not None:
            h = min(h, gap / settings.cells_across)
    nodes = (round((x1 - x0) / h) + 1) * (round((y1 - y0) / h) + 1)
    if nodes <= settings.max_cells:
        return h
    if given is not None:
        raise ScenarioError(f"a {given:g} m grid on the field's {x1 - x0:g} x {y1 - y0:g} m box has {nodes} nodes, "
                            f"more than time_to_go.max_cells = {settings.max_cells} (the HJB solve takes about "
                            "0.2 ms and 3 kB a node): use a coarser resolution or raise max_cells", key,
                            scenario.source)
    coarse = h
    while (round((x1 - x0) / coarse) + 1) * (round((y1 - y0) / coarse) + 1) > settings.max_cells:
        coarse *= 1.05
    warnings.warn(f"{scenario.source}: time_to_go: the narrowest water needs {h:.3g} m cells ({nodes} nodes), "
                  f"more than time_to_go.max_cells = {settings.max_cells}; using {coarse:.3g} m cells "
                  "(set time_to_go.resolution or max_cells to choose)", stacklevel=3)
    return coarse
