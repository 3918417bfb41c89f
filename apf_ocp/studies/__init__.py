"""The thesis's studies as plain functions returning Results and the numbers a table needs.

One module per chapter: :mod:`.chapter3` (Tables 3.1-3.5, Sections 3.3 and 3.5)
and :mod:`.chapter4` (Tables 4.1-4.3).  Each study runs the scenario files of
``problems/thesis`` with ``--set``-style overrides, so every number in the report
can be re-run from the CLI with the same keys; :mod:`apf_ocp.report` renders them.

Imports ``api``, ``ocp``, ``scenario``, ``sim`` and the foundation.
"""
from ..resources import thesis_file
from . import chapter3, chapter4
from .chapter3 import (ATTRACTIVES, PHASES, STUDY_T_MAX, U_MAX_CASES, parametric_overrides,
                       parametric_study)
from .chapter4 import SANDBAR_FRACTIONS, sailboat_apf_study, sailboat_overrides
from .common import MOTORBOAT, SAILBOAT, thesis_scenario

__all__ = ["chapter3", "chapter4", "thesis_file", "thesis_scenario", "MOTORBOAT", "SAILBOAT", "U_MAX_CASES",
           "ATTRACTIVES", "PHASES", "STUDY_T_MAX", "parametric_overrides", "parametric_study",
           "SANDBAR_FRACTIONS", "sailboat_overrides", "sailboat_apf_study"]
