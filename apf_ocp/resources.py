"""Shipped files: the scenario files, the thesis's reference tables and the report's notes.

Installed, the scenario files live in the package as ``apf_ocp.problems``; in a
source checkout (``apf_ocp`` imported from the repository) they are ``problems/``.
"""
from __future__ import annotations

import json
import os
from importlib import resources


def thesis_tables() -> dict:
    """The thesis's tables (``apf_ocp/data/thesis_tables.json``)."""
    return json.loads(resources.files("apf_ocp").joinpath("data/thesis_tables.json").read_text())


def problem_path(relative: str) -> str:
    """Path of a shipped scenario file, e.g. ``problem_path("thesis/motorboat.toml")``."""
    try:
        return os.fspath(resources.files("apf_ocp.problems").joinpath(relative))
    except ModuleNotFoundError:
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        return os.path.join(here, "problems", relative)


def thesis_file(name: str) -> str:
    """Path of one of the thesis's scenario files, e.g. ``thesis_file("motorboat.toml")``."""
    return problem_path(f"thesis/{name}")


def note_text(name: str) -> str:
    """The text of a report note template, ``apf_ocp/data/notes/<name>.md``."""
    return resources.files("apf_ocp").joinpath(f"data/notes/{name}.md").read_text()


def cache_root() -> str:
    """The folder for computed things worth keeping between runs: ``APF_OCP_CACHE``, else
    ``~/.cache/apf-ocp`` (generated C in ``codegen/``, time-to-go fields in ``time_to_go/``)."""
    return os.environ.get("APF_OCP_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "apf-ocp")
