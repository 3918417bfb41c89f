"""The minimum-time OCP's starts (``ocp.initial_guess``): which guesses are solved, in what
order, and which optimum is kept (:func:`solve_problem`)."""
from __future__ import annotations

from ..guidance.apf_rollout import apf_guess
from .initial_guess import detour_guesses, guesses, interpolate_solution, time_to_go_guess
from ..zermelo.field import cached_time_to_go
from .problem import REFINE, OCPProblem, coarse_problem, relaxed_problem


def strategy(problem: OCPProblem) -> str:
    """The initial-guess strategy: ``ocp.initial_guess``, with "auto" meaning
    "relaxed" for vehicles with a control relaxation and "line" otherwise."""
    choice = problem.settings.initial_guess
    if problem.relaxation is not None:
        return "line"  # a relaxed problem is its own seed
    if choice == "auto":
        sc = problem.scenario
        return "relaxed" if sc.vehicle.relaxation(sc.wind) is not None else "line"
    return choice


def solve_problem(problem: OCPProblem, starts: int | None = None, w0=None, lam=None, warm=False):
    """Solve from ``w0`` (and duals ``lam`` = (lam_w, lam_g)), or by the problem's
    initial-guess strategy; returns (best Solution, list of all Solutions).

    - "relaxed": ``starts`` straight-line guesses (final times spread about the
      heuristic) solve the convexified OCP; its best optimum, mapped back to the
      vehicle's controls, seeds the original OCP.  The relaxed problem has far
      fewer local optima, and its optimum lies on the original control set.
    - "line": ``starts = 1`` is one cold solve from the default straight-line
      guess; more starts are solved on a coarse grid and the ``REFINE`` best
      coarse optima are refined on the full grid.
    - "apf": the APF rollout, resampled onto the grid, seeds one solve.
    - "time_to_go": the characteristic path of the time-to-go field, resampled onto the
      grid, seeds one solve (the heading boat, the motorboat); a sailboat's path seeds one
      relaxed solve, whose optimum seeds the original, as "relaxed" does.

    The time-to-go start is not part of the default ("auto"): its field costs seconds to
    build, 10-70 times the default search (docs/time_to_go.md).
    """
    p = problem.parameters()
    if w0 is not None:
        lam_w, lam_g = lam if lam is not None else (None, None)
        sol = problem.nlp.solve(p, w0, lam_w, lam_g, warm=warm)
        sol.extra["guess"] = "given"
        return sol, [sol]
    n = problem.settings.starts if starts is None else starts
    how = strategy(problem)
    if how in ("line", "relaxed") and problem.relaxation is None and n > 1 and detour_guesses(problem):
        return _island_search(problem, p, how)
    return _search(problem, p, n, how)


#: the island search refines at most this many of its best coarse (or relaxed) optima
ISLAND_REFINE = 4
#: two refined optima agree when their t_f differ by at most this (relative)
ISLAND_AGREE = 1e-4


def _island_search(problem: OCPProblem, p, how: str):
    """(best, all Solutions) of the default search with islands on the way: a seed for each
    way round them (:func:`~apf_ocp.ocp.initial_guess.detour_guesses`), the APF rollout, the
    straight line and, when its field is already computed, the time-to-go path are solved on the coarse grid ("line") or over the convexified control
    set ("relaxed"); their optima, best first, are refined on the full grid (mapped back to
    the vehicle's controls for "relaxed") until the best refined optimum is found twice (to
    ISLAND_AGREE), or ISLAND_REFINE are refined.  The best refined optimum is kept."""
    sc = problem.scenario
    seeds_of = relaxed_problem(problem) if how == "relaxed" else coarse_problem(problem)
    prefix = "relaxed: " if how == "relaxed" else f"coarse N={seeds_of.nodes}: "
    seeds = detour_guesses(seeds_of) + guesses(seeds_of, 1)
    if sc.vehicle.has_velocity_state:  # the APF law steers a velocity
        seeds.append(("APF rollout", apf_guess(seeds_of)))
    if cached_time_to_go(sc, knowledge_scale=problem.settings.knowledge_scale, compute=False) is not None:
        w0, label = time_to_go_guess(seeds_of)  # a field already in memory or on disk costs nothing
        seeds.append((label, w0))
    sols = _solve_guesses(seeds_of, p, seeds, prefix)
    ranked = sorted((s for s in sols if s.success), key=lambda s: s.t_f) or sorted(sols, key=lambda s: s.max_violation)
    refined = []
    for s in ranked[:ISLAND_REFINE]:
        if how == "relaxed":
            controls = sc.vehicle.relaxation(sc.wind).to_controls(s.controls)
            w0 = problem.nlp.pack(s.states, controls, s.t_f)
        else:
            w0 = problem.nlp.pack(*interpolate_solution(s, problem.nodes))
        sol = problem.nlp.solve(p, w0, seeded=how == "relaxed")
        sol.extra["guess"] = f"refined from {s.extra['guess']} (t_f {s.t_f:.4f})"
        sol.extra["w0"] = w0  # the seed on the full grid (the generated C OCP starts from it)
        refined.append(sol)
        ok = [r.t_f for r in refined if r.success]
        if len(ok) >= 2 and sum(abs(t - min(ok)) <= ISLAND_AGREE * min(ok) for t in ok) >= 2:
            break  # the best refined optimum, found twice
    return _best(refined), sols + refined


def _search(problem: OCPProblem, p, n: int, how: str):
    """(best, all Solutions) of the strategy ``how`` (see :func:`solve_problem`)."""
    if how == "relaxed":
        seed, best, sols = relaxed_seed(problem, n)
        sol = problem.nlp.solve(p, seed, seeded=True)
        sol.extra["guess"] = f"from the relaxed optimum (t_f {best.t_f:.4f})"
        sols.append(sol)
        if sol.success or not best.success:
            return sol, sols
        how, n = "line", max(n, 2)  # the mapped seed failed: fall back to multi-start
    if how == "time_to_go":
        return _time_to_go_start(problem, p)
    if how == "apf":
        sol = problem.nlp.solve(p, apf_guess(problem))
        sol.extra["guess"] = "APF rollout"
        return sol, [sol]
    if n == 1 or problem.nodes <= 10:
        sols = _solve_guesses(problem, p, guesses(problem, n))
        return _best(sols), sols
    coarse = coarse_problem(problem)
    sols = _solve_guesses(coarse, p, guesses(coarse, n), f"coarse N={coarse.nodes}: ")
    ranked = sorted((s for s in sols if s.success), key=lambda s: s.t_f) or sols
    refined = []
    for s in ranked[:REFINE]:
        sol = problem.nlp.solve(p, problem.nlp.pack(*interpolate_solution(s, problem.nodes)))
        sol.extra["guess"] = f"refined from {s.extra['guess']} (t_f {s.t_f:.4f})"
        refined.append(sol)
    return _best(refined), sols + refined


def _time_to_go_start(problem: OCPProblem, p):
    """(the Solution, all Solutions) from the time-to-go field's characteristic path: one
    solve; for a vehicle with a control relaxation (the sailboat), the path seeds one relaxed
    solve, whose optimum seeds the original (the field is a speed reduction for it: its path,
    not its times)."""
    sc = problem.scenario
    if sc.vehicle.has_velocity_state and sc.vehicle.relaxation(sc.wind) is not None:
        relaxed = relaxed_problem(problem)
        guess, label = time_to_go_guess(relaxed)
        best = relaxed.nlp.solve(p, guess)
        best.extra["guess"] = f"relaxed: {label}"
        controls = sc.vehicle.relaxation(sc.wind).to_controls(best.controls)
        sol = problem.nlp.solve(p, problem.nlp.pack(best.states, controls, best.t_f), seeded=True)
        sol.extra["guess"] = f"from the relaxed optimum (t_f {best.t_f:.4f}) seeded by the {label}"
        return sol, [best, sol]
    guess, label = time_to_go_guess(problem)
    sol = problem.nlp.solve(p, guess)
    sol.extra["guess"] = label
    return sol, [sol]


def relaxed_seed(problem: OCPProblem, starts: int):
    """(w0, best relaxed Solution, all relaxed Solutions): the convexified OCP solved
    from ``starts`` guesses, its best optimum mapped back to the vehicle's controls
    on ``problem``'s grid, as a start for the original OCP."""
    relaxed = relaxed_problem(problem)
    sols = _solve_guesses(relaxed, problem.parameters(), guesses(relaxed, starts), "relaxed: ", agree=True)
    best = _best(sols)
    controls = problem.scenario.vehicle.relaxation(problem.scenario.wind).to_controls(best.controls)
    return problem.nlp.pack(best.states, controls, best.t_f), best, sols


#: the relaxed multi-start stops when two successful starts reach the same t_f to this (relative)
AGREE_RTOL = 1e-6


def _solve_guesses(problem: OCPProblem, p, guesses_list, prefix="", agree=False):
    """Solve from each guess; with ``agree``, stop once two successful solves reach the
    same t_f (to AGREE_RTOL): the convexified problem has few local optima."""
    sols = []
    for label, guess in guesses_list:
        sol = problem.nlp.solve(p, guess)
        sol.extra["guess"] = prefix + label
        sols.append(sol)
        if agree and sol.success and any(s is not sol and s.success and
                                         abs(s.t_f - sol.t_f) <= AGREE_RTOL * abs(sol.t_f) for s in sols):
            break
    return sols


def seed_build_s(problem: OCPProblem) -> float:
    """Build time of the NLPs the default solve adds (relaxed seed, coarse grid) and of
    the solver instances built on first use."""
    return problem.nlp.solver_build_s + sum(q.build_s + q.nlp.solver_build_s
                                            for q in (problem.relaxed, problem.coarse) if q is not None)


def _best(sols):
    ok = [s for s in sols if s.success]
    return min(ok, key=lambda s: s.t_f) if ok else min(sols, key=lambda s: s.max_violation)
