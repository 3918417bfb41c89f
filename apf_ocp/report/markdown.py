"""Markdown for the report: numbers as scenario files write them, tables, notes from templates.

Plain functions of plain values; :mod:`apf_ocp.report` composes them.
"""
from __future__ import annotations

import os
import re
from string import Template

from ..resources import note_text

def fmt(value, digits=2):
    return "–" if value is None else value if isinstance(value, str) else f"{value:.{digits}f}"


def num(value) -> str:
    """A setting as written in a scenario file: 0.1, 100, 1e-5."""
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + m.group(1).replace("+", "") + m.group(2), f"{value:g}")


def matrix_text(Q) -> str:
    """A 2 x 2 matrix: I/500 when it is a multiple of the identity."""
    (a, b), (c, d) = Q
    if b == 0 and c == 0 and a == d and a > 0:
        return f"I/{num(1.0 / a)}"
    return "[" + ", ".join("[" + ", ".join(num(v) for v in row) + "]" for row in Q) + "]"


def count_words(n: int) -> str:
    words = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")
    return words[n] if 0 <= n < len(words) else str(n)


def knowledge_text(scale: float, none: str, full: str) -> str:
    """How a guidance law's knowledge of the current reads in a note."""
    return none if scale == 0 else full if scale == 1 else f"{full} at {num(scale)} of its strength"


def ms(seconds: float, digits: int = 1) -> str:
    return f"{seconds * 1e3:.{digits}f} ms"


def md_table(header: str, rows) -> str:
    """A markdown table; ``header`` is its cells joined by " | "."""
    cells = header.split(" | ")
    lines = ["| " + " | ".join(cells) + " |", "|" + "---|" * len(cells)]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def fill_note(name: str, **values) -> str:
    """The note template ``data/notes/<name>.md`` filled with ``values`` (numbers as
    scenario settings are written); its wrapped lines are joined into paragraphs."""
    text = "\n\n".join(" ".join(p.split()) for p in re.split(r"\n\s*\n", note_text(name).strip()))
    return Template(text).substitute({k: v if isinstance(v, str) else num(v) for k, v in values.items()})


def md_section(title: str, *blocks, figures=()) -> str:
    """A report section: heading, blocks, then the figures as (label, path)."""
    images = [f"![{label}](figures/{os.path.basename(path)})" for label, path in figures]
    return f"## {title}\n\n" + "\n\n".join(list(blocks) + images) + "\n"


def method_table(thesis_rows, ours, t_f_digits) -> str:
    """Tables 4.2/4.3: each thesis row (U_max, method) beside our Result ``ours(row)``."""
    rows = [[f"{t['u_max']:g}", t["method"], fmt(t["t_f"], t_f_digits), fmt(r.t_f, 2), fmt(t["total_distance"]),
             fmt(r.total_distance), fmt(t["x_distance_from_goal"]), fmt(r.x_distance_from_goal),
             fmt(r.final_speed), fmt(t["total_run_time_s"], 3), fmt(r.compute.total_s, 3)]
            for t, r in ((t, ours(t)) for t in thesis_rows)]
    return md_table("U_max | method | thesis t_f | our t_f | thesis distance | our distance | thesis x-dist | "
                  "our x-dist | our final speed | thesis run time | our run time", rows)
