"""The minimum-time optimal control problem (Eq. 3.8) on the compiled model.

min T  s.t.  x_{k+1} = F(x_k, u_k, T/N),  x_0 = start,  x_N = goal,
             u_lo <= u_k <= u_hi,  g(u_k) <= 0,  0 <= y_k <= width (banks).

F is RK4 with substeps on the planner's model ("rk4"), or the Appendix A
closed-form step that Listings B.4-B.6 use ("thesis").  The NLP is built once
per (scenario, settings) by :class:`~apf_ocp.model.transcription.MultipleShooting`;
the problem has several local optima, so by default several initial guesses
are solved and the best optimum is kept.

This module is the public face; the parts live in :mod:`apf_ocp.ocp.problem` (the NLPs),
:mod:`apf_ocp.ocp.search` (the starts) and :mod:`apf_ocp.ocp.run` (the Result).

Imports ``guidance`` (the APF rollout seed) and every layer below it.
"""
from __future__ import annotations

from .initial_guess import guesses
from .problem import (CHECK_SUBSTEPS, COARSE_NODES, PROPAGATE_SPLIT, REFINE, OCPProblem, build_ocp,
                      check_current_speed, coarse_problem, relaxed_problem)
from .run import OpenLoop, ocp_result, propagate, run_ocp
from .search import AGREE_RTOL, relaxed_seed, seed_build_s, solve_problem, strategy

__all__ = ["guesses", "CHECK_SUBSTEPS", "COARSE_NODES", "PROPAGATE_SPLIT", "REFINE", "OCPProblem", "build_ocp",
           "check_current_speed", "coarse_problem", "relaxed_problem", "OpenLoop", "ocp_result", "propagate",
           "run_ocp", "AGREE_RTOL", "relaxed_seed", "seed_build_s", "solve_problem", "strategy"]
