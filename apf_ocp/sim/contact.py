"""The world's solid parts along one plant step: banks, islands and the finish line.

The plant's step (``Model.step_path``) returns the positions at its RK4
substeps; the path between two of them is taken as the chord, which at the
plant's resolution (8 substeps a step) is off the true path by at most
|a| (dt/8)^2 / 8: 2e-5 m at 1 m/s^2 and dt = 0.1 s.  A contact is the first place
along that polyline where it leaves the river (y < 0 or y > width) or enters an
island; the run then ends there, on the bank or the shore, as ``hit_bank`` or
``collision``.  Where the finish line is crossed first, there is no contact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


#: how far past a bank [m] still counts as on it (an NLP's bank bound holds to its
#: tolerance); the simulator puts such a point back on the bank
BANK_TOL = 1e-6


def onto_banks(states, width):
    """``states`` (rows of [x, y, ...], or one state) with every y within ``BANK_TOL``
    past a bank put back on it (a copy, float); ``width`` None: no banks."""
    out = np.array(states, dtype=float)
    if width is None:
        return out
    y = out[..., 1]
    y[(y < 0.0) & (y >= -BANK_TOL)] = 0.0
    y[(y > width) & (y <= width + BANK_TOL)] = width
    return out


@dataclass(frozen=True)
class Contact:
    """Where along a step's polyline the path first meets a bank or an island."""
    kind: str            # "bank" or "island"
    segment: int         # substep index j: between positions j and j + 1
    fraction: float      # along that chord, in [0, 1]
    bank_y: float | None = None
    island: int | None = None

    def time(self, dt: float, substeps: int) -> float:
        """The time into the step [s] at the contact (along the chord)."""
        return (self.segment + self.fraction) * dt / substeps


def first_contact(scenario, positions, line_y: float | None = None) -> Contact | None:
    """The first contact along the polyline ``positions`` (2 x (S + 1)), or None;
    segments after the first crossing of the finish line ``line_y`` are ignored."""
    P = np.asarray(positions, float)
    width, islands = scenario.width, scenario.islands
    ys = P[1]
    out_of_river = width is not None and (np.any(ys < -BANK_TOL) or np.any(ys > width + BANK_TOL))
    near_island = False
    if islands:
        seg = np.max(np.hypot(np.diff(P[0]), np.diff(P[1]))) if P.shape[1] > 1 else 0.0
        # clearance is a lower bound on the distance from the shore (exact for circles): every
        # point of a chord lies within half its length of an end
        near_island = any(np.min(island.clearance(P.T)) <= 0.5 * seg for island in islands)
    if not (out_of_river or near_island):
        return None
    for j in range(P.shape[1] - 1):
        p0, p1 = P[:, j], P[:, j + 1]
        events = []
        if width is not None:
            for bank, outside in ((0.0, p1[1] < -BANK_TOL), (width, p1[1] > width + BANK_TOL)):
                if outside:
                    events.append(Contact("bank", j, _fraction(p0[1], p1[1], bank), bank_y=bank))
        for i, island in enumerate(islands):
            s = island.segment_entry(p0, p1)
            if s is not None:
                events.append(Contact("island", j, s, island=i))
        line = None if line_y is None else _crossing(p0[1], p1[1], line_y)
        if line is not None:  # the finish comes first unless a contact is before it
            events = [e for e in events if e.fraction < line]
            return min(events, key=lambda e: e.fraction) if events else None
        if events:
            return min(events, key=lambda e: e.fraction)
    return None


def _fraction(a: float, b: float, target: float) -> float:
    return 0.0 if b == a else min(max((target - a) / (b - a), 0.0), 1.0)


def _crossing(a: float, b: float, target: float) -> float | None:
    """The fraction where a -> b passes ``target``, or None."""
    if (a - target) * (b - target) > 0 or a == b:
        return None
    return _fraction(a, b, target)


def root_in_step(step, x0, u, lo: float, hi: float, f, f_lo: float, f_hi: float):
    """(h, x) with f(step(x0, u, h)) = 0 for h in [lo, hi], where f changes sign:
    safeguarded secant steps on the plant (to 1e-12 in f)."""
    h, xh = hi, None
    for _ in range(60):
        h = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        if not lo < h < hi:
            h = 0.5 * (lo + hi)
        xh = np.asarray(step(x0, u, h)).ravel()
        fh = f(xh)
        if abs(fh) < 1e-12 or hi - lo < 1e-14:
            break
        if fh * f_lo < 0:
            hi, f_hi = h, fh
        else:
            lo, f_lo = h, fh
    return h, xh
