"""The real-time iteration (RTI) of the hybrid's fixed-horizon RH NLP (``hybrid.scheme = "rti"``).

One SQP step per update instead of a full solve (Diehl's real-time iteration): the NLP

    min f(w, p)  s.t.  lbg <= g(w, p) <= ubg,  lbw <= w <= ubw      (MultipleShooting, p = [x, goal, t])

is linearised at the previous plan shifted by the applied step, w_bar (its first state the plan's own
prediction, not the measurement), with the shifted multipliers lam_bar:

    min_d  1/2 d' H d + grad f(w_bar)' d
    s.t.   lbg - g(w_bar) <= J(w_bar) d <= ubg - g(w_bar),   lbw - w_bar <= d <= ubw - w_bar

H the Hessian at (w_bar, lam_bar) of the cost plus the path, island and terminal rows times their
multipliers (the dynamics' second derivatives left out: Gauss-Newton in the gaps, which were 2/3 of
the sailboat's preparation), each stage block shifted by its Gershgorin bound to eigenvalues of at
least ``HESSIAN_MARGIN`` (:func:`convex_blocks`), so the QP is convex.  A free final time (the capture
OCP) is a state T_k of every stage with T_{k+1} = T_k, so the stage structure holds.  The measured
state x enters only the initial-state rows x_0 - x = 0, whose bounds move by x - x_bar_0: everything
else, the *preparation* (shift, derivatives, Hessian clipping, QP matrices), does not depend on x
(checked when built), and the *feedback* is that bound shift and one QP solve.  The new plan is
w_bar + d, its multipliers the QP's (a full step, no line search).

The QP is condensed onto the controls (and a free T_0) and solved by DAQP when CasADi has it
(guidance/condensing.py); else HPIPM's stage-structured OCP QP (rows reordered to HPIPM's
[gap_0, lincon_0, gap_1, ...] from the constraint Jacobian's pattern), else ``hybrid.qpsol``.

The step is accepted when the new point is finite, its primal violation is at most
``RTI_PRIMAL_TOL`` and the Lagrangian's gradient at most ``RTI_DUAL_TOL`` (both at the measured state);
otherwise another SQP step is taken from it, at most ``RTI_MAX_STEPS`` in all; when none passes, the
least violated step's plan is held (``RTI_APPLY_TOL``), and only beyond that does the update run
today's full warm solve of the same NLP (with its strict KKT check).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .condensing import CondensedQP, StageQP, condensable
from .rh_update import KKT_DUAL_TOL, KKT_PRIMAL_TOL

#: the accepted RTI step's largest constraint violation.  A linearised step leaves O(|d|^2) on the
#: quadratic rows, which the next step closes: the thrust norm |a|^2 - a_max^2 [m^2/s^4] (0.1: 5 % over
#: a_max = 1, which the plant's saturation clips, counted in limited_steps), the sailboat's push disk
#: (mapped back to sail angle and drag within their bounds), gaps [m, m/s], island and braking rows [m].
#: Measured: 1e-2 rejected 25 of 27 sailboat steps (median violation 0.03-0.06, the push disk), 1e-1 5 of 28
RTI_PRIMAL_TOL = 1e-1
#: the accepted RTI step's |grad L|_inf: one step is not converged (RTI tracks the optimum, a
#: Newton step further per update); this bounds how far from stationary the applied plan may be
RTI_DUAL_TOL = 1e-1
#: the smallest eigenvalue of each stage's Hessian block after the shift: the controls' curvature where
#: the Hessian has none (thrust and push enter the dynamics linearly), so a step stays local.
#: Measured (Table 3.1 sailboat, time-to-go terminal): with the dynamics' exact curvature 1e-4 rejected
#: every step and 3e-2 was used; without it (Gauss-Newton gaps) 3e-2 left t_f/OCP 1.100 / 1.104 at
#: U_max 5 / 10 (full scheme 1.070 / 1.074), 1e-2 1.080 / 1.086, 3e-3 1.063 / 1.071, 1e-3 1.055 / 1.062
#: with 1-2 more rejected steps, 1e-1 1.180 / 1.138
HESSIAN_MARGIN = 3e-3
#: the most SQP steps of one warm update: a step that fails the bounds is followed by another from its
#: point (linearised there, one QP), and only after RTI_MAX_STEPS rejected steps does the full solve run
RTI_MAX_STEPS = 5
#: the largest violation of the plan held after RTI_MAX_STEPS rejected steps, the least violated step's
#: (``rti_step`` = -1): the next update steps on from it; a larger one runs the full solve instead
RTI_APPLY_TOL = 0.5

#: HPIPM's own defaults of the five options CasADi's generated HPIPM C never sets.  CasADi's Python
#: interface (3.7-3.8) rejects these names ("Unknown option") and takes them from HPIPM's
#: d_set_default_ocp_qp_ipm_arg instead, so they are recorded here, for a generated QP to set
HPIPM_UNSET_DEFAULTS = {"dual_gap_max": 1e15, "lam0_min": 1e-9, "t0_min": 1e-9, "t0_init": 2, "update_fact_exit": 1}
#: the HPIPM options passed: its "robust" mode, its residual bounds at 1e-6 instead of the mode's 1e-8.
#: Measured (motorboat, U_max 5): at 1e-8 the QPs of the braking phase stalled at iter_max = 50 (1 ms
#: each, against 0.2 ms at 6 iterations) and their steps passed the RTI bounds anyway; at 1e-6 each
#: takes at most 11 iterations and the same 44 of 52 steps are accepted
HPIPM_OPTIONS = {"mode": "robust", "iter_max": 20, "warm_start": 0,
                 "res_g_max": 1e-6, "res_b_max": 1e-6, "res_d_max": 1e-6, "res_m_max": 1e-6}


#: the dense QP solver of the condensed QP (guidance/condensing.py), used when CasADi has it
CONDENSED_QPSOL = "daqp"
#: the most intervals the QP is condensed at: the condensing's symbolic graph grows with N^2 (and its
#: build faster): the motorboat's RH NLP built in 1.6 / 3.1 / 9.6 s at N = 16 / 32 / 64 condensed, against
#: 1.2 / 1.8 s at N = 32 / 64 with HPIPM's stage-structured QP (and N = 200, hybrid.dt = 0.01 s, did
#: not build in minutes); beyond it the QP stays stage-structured (HPIPM)
CONDENSE_MAX_NODES = 16


def rti_qpsol(qpsol: str) -> str:
    """The RTI's QP solver: HPIPM when this CasADi has it, else ``qpsol`` (``hybrid.qpsol``)."""
    return "hpipm" if ca.has_conic("hpipm") else qpsol


def stage_spans(nlp):
    """Each stage's slice of w: z_k = x_k (and T_k with a free final time), then u_k (k < N)."""
    ends = [nlp.u_slice(k).stop for k in range(nlp.N)] + [nlp.nw]
    return [slice(nlp.x_slice(k).start, ends[k]) for k in range(nlp.N + 1)]


def stage_structure(nlp):
    """HPIPM's view of a MultipleShooting NLP: (row order, nz per stage, nu per stage, ng per stage)."""
    order, nz, nu, ng, _ = stage_rows(nlp)
    return order, nz, nu, ng


def stage_rows(nlp):
    """:func:`stage_structure` from the constraint Jacobian's pattern, and each stage's rows
    (gap rows, then its own constraints).  A row touching stage k and
    k + 1 is one of stage k's gap rows z_{k+1} - F(z_k, u_k); a row touching stage k only is one of
    its constraints (the initial state's, the path's, at N the terminal ones).  With a free final
    time z_k = [x_k; T_k] and T_{k+1} = T_k is a gap row, so the structure holds."""
    N, nz = nlp.N, nlp.nz
    stage = np.full(nlp.nw, -1)
    for k, span in enumerate(stage_spans(nlp)):
        stage[span] = k
    jac = ca.jacobian(nlp.nlp["g"], nlp.nlp["x"]).sparsity()
    gaps, lincon = [[] for _ in range(N)], [[] for _ in range(N + 1)]
    rows, cols = np.array(jac.get_triplet()[0]), np.array(jac.get_triplet()[1])
    for r in range(nlp.ng):
        touched = stage[cols[rows == r]]
        lo, hi = int(touched.min()), int(touched.max())
        if hi == lo:
            lincon[lo].append(r)
        elif hi == lo + 1:
            gaps[lo].append(r)
        else:
            raise ValueError(f"constraint row {r} couples stages {lo} and {hi}: not an OCP structure")
    if any(len(rows_k) != nz for rows_k in gaps):
        raise ValueError("each stage needs nz gap rows")
    order = [r for k in range(N) for r in gaps[k] + lincon[k]] + lincon[N]
    per_stage = [gaps[k] + lincon[k] for k in range(N)] + [lincon[N]]
    return order, [nz] * (N + 1), [nlp.nu] * N + [0], [len(c) for c in lincon], per_stage


def qp_options(qpsol: str, structure) -> dict:
    """The conic options: HPIPM gets the stage structure; every solver keeps quiet and does not raise."""
    _, nx, nu, ng = structure[:4]
    if qpsol == "hpipm":
        return {"N": len(nx) - 1, "nx": nx, "nu": nu, "ng": ng, "hpipm": dict(HPIPM_OPTIONS), "error_on_fail": False}
    return {"qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
            "daqp": {"error_on_fail": False},
            "osqp": {"error_on_fail": False, "osqp": {"verbose": False}}}[qpsol]


class RealTimeIteration:
    """The RTI step of ``nlp`` (a fixed-horizon :class:`~apf_ocp.model.transcription.MultipleShooting`
    with p = [x_start, goal, t]) as two CasADi Functions:

    ``prepare(w_bar, lam_g_bar, t) -> (qp_matrices, qp_vectors)`` the QP at the shifted plan,
    independent of the measurement, packed (``self.form``: the condensed QP of guidance/condensing.py
    with DAQP, else HPIPM's stage QP, its rows in ``order``), and
    ``feedback(x, w_bar, lam_w_bar, lam_g_bar, qp_matrices, qp_vectors) -> (w, lam_w, lam_g)``
    the measured state embedded and one QP solve.
    """

    def __init__(self, nlp, goal, qpsol: str):
        self.nlp, self.qpsol = nlp, qpsol
        nx, nw, ng = nlp.nx, nlp.nw, nlp.ng
        self.goal = ca.DM(goal)
        if nlp.np != 2 * nx + nlp.n_prev + 1:
            raise ValueError("the real-time iteration expects p = [x_start, goal, (u_prev,) t]")
        *self.structure, self.stage_rows = stage_rows(nlp)
        order = self.structure[0]
        self.order = order
        w, p = nlp.nlp["x"], nlp.nlp["p"]
        lam = type(w).sym("lam_g", ng)
        g, f = nlp.nlp["g"], nlp.nlp["f"]
        # the measurement enters the initial-state rows only, as g_i = x_0i - x_i
        x_start = p[:nx]
        dep_g = ca.jacobian(g, x_start).sparsity()
        self.initial_rows = sorted(set(dep_g.get_triplet()[0]))
        if len(self.initial_rows) != nx or ca.jacobian(f, x_start).nnz() or dep_g.nnz() != nx:
            raise ValueError("the measured state must enter only the initial-state rows")
        # the Lagrangian's curvature without the dynamics' (their second derivatives were 2/3 of the
        # sailboat's preparation): the cost's and the path, island and terminal rows' only
        curved = sorted(set(range(ng)) - {r for k in range(nlp.N) for r in self.stage_rows[k][:nlp.nz]})
        hess = convex_blocks(ca.hessian(f + ca.dot(lam[curved], g[curved]), w)[0], nlp)
        lin = linearisation(w, p, lam, [g, ca.jacobian(g, w), ca.gradient(f, w), hess])
        j_sp, h_sp = lin.sparsity_out(1), hess.sparsity()
        if nlp.N <= CONDENSE_MAX_NODES and condensable(nlp, nlp.initial_rows) and ca.has_conic(CONDENSED_QPSOL):
            self.qpsol = CONDENSED_QPSOL
            self.form = CondensedQP(nlp, self.stage_rows, nlp.initial_rows, j_sp, h_sp, CONDENSED_QPSOL)
        else:
            self.form = StageQP(nlp, order, self.initial_rows, j_sp, h_sp, qpsol, qp_options(qpsol, self.structure))
        self.qp = self.form.qp

        wb, lgb, t = ca.MX.sym("w_bar", nw), ca.MX.sym("lam_g_bar", ng), ca.MX.sym("t")
        p_bar = nlp.parameter_vector(wb[nlp.x_slice(0)], self.goal, t, w=wb)  # the plan's own x_0: no measurement
        names = ["qp_matrices", "qp_vectors"]
        # the QP's data from the linearisation, as SX: straight-line C, and faster in Python than MX's calls
        sx = [ca.SX.sym("g", ng), ca.SX.sym("J", j_sp), ca.SX.sym("grad_f", nw), ca.SX.sym("H", h_sp),
              ca.SX.sym("w_bar", nw)]
        qp_data = ca.Function("rti_qp_data", sx, list(self.form.prepare(*sx)), ["g", "J", "grad_f", "H", "w_bar"], names)
        gv, jv, gf, hv = lin(wb, p_bar, lgb)
        self.prepare = ca.Function("rti_prepare", [wb, lgb, t], qp_data(gv, jv, gf, hv, wb),
                                   ["w_bar", "lam_g_bar", "t"], names)

        x, lwb = ca.MX.sym("x", nx), ca.MX.sym("lam_w_bar", nw)
        data = [ca.MX.sym(n, self.prepare.sparsity_out(i)) for i, n in enumerate(names)]
        d, lam_w, lam_g = self.form.solve(*data, x - wb[nlp.x_slice(0)], lwb, lgb)
        self.feedback = ca.Function("rti_feedback", [x, wb, lwb, lgb] + data, [wb + d, lam_w, lam_g],
                                    ["x", "w_bar", "lam_w_bar", "lam_g_bar"] + names, ["w", "lam_w", "lam_g"])
        # the step and its acceptance test (x, w_bar, lam_w_bar, lam_g_bar, t) -> (w, lam_w, lam_g, accept, viol, dual)
        w_new, lw_new, lg_new = self.iterate(x, wb, lwb, lgb, t)
        viol, dual = nlp.kkt_function()(w_new, nlp.parameter_vector(x, self.goal, t, w=wb), lw_new, lg_new)
        self.check = ca.Function("rti_check", [x, wb, lwb, lgb, t],
                                 [w_new, lw_new, lg_new, checked(w_new, viol, dual, RTI_PRIMAL_TOL, RTI_DUAL_TOL),
                                  viol, dual], ["x", "w_bar", "lam_w_bar", "lam_g_bar", "t"],
                                 ["w", "lam_w", "lam_g", "accept", "primal_violation", "dual_residual"])

    def steps_function(self, kkt, primal_tol=RTI_PRIMAL_TOL, dual_tol=RTI_DUAL_TOL) -> ca.Function:
        """``rti_steps(x, p, w_bar, lam_w_bar, lam_g_bar, qp_matrices, qp_vectors) -> (w, lam_w, lam_g, ok,
        viol, dual, steps)``: the step of the prepared QP at the measured x, then further SQP steps from each
        rejected one, at most RTI_MAX_STEPS in all, until one passes ``primal_tol`` / ``dual_tol`` of
        ``kkt(w, p, lam_w, lam_g)`` (p the NLP's parameters, its last entry t): the first that passes with
        ``ok`` = 1 and its number of steps, else the last with ``ok`` = 0 (the capture OCP's updates)."""
        nlp = self.nlp
        x, p = ca.MX.sym("x", nlp.nx), ca.MX.sym("p", nlp.np)
        point = [ca.MX.sym("w", nlp.nw), ca.MX.sym("lw", nlp.nw), ca.MX.sym("lg", nlp.ng), ca.MX.sym("v"), ca.MX.sym("d")]
        ins = [x, p] + point
        rejected = ca.Function("rti_none", ins, point[:3] + [ca.MX(0)] + point[3:] + [ca.MX(RTI_MAX_STEPS)])
        for steps in range(RTI_MAX_STEPS, 0, -1):
            if steps > 1:  # one more step from the rejected one's point
                new = list(self.iterate(x, *point[:3], p[-1]))
            else:  # the first: the prepared QP
                bar = [ca.MX.sym("w_bar", nlp.nw), ca.MX.sym("lam_w_bar", nlp.nw), ca.MX.sym("lam_g_bar", nlp.ng)]
                data = [ca.MX.sym(self.prepare.name_out(i), self.prepare.sparsity_out(i)) for i in range(2)]
                new = list(self.feedback(x, *bar, *data))
            new += list(kkt(*new[:1], p, *new[1:3]))
            keep = ca.Function(f"rti_kept_{steps}", ins, point[:3] + [ca.MX(1)] + point[3:] + [ca.MX(steps)])
            outs = ca.Function.conditional(f"rti_or_step_{steps}", [rejected], keep)(
                checked(new[0], new[3], new[4], primal_tol, dual_tol), x, p, *new)
            rejected = ca.Function(f"rti_steps_{steps}", [x, p] + (bar + data if steps == 1 else point), outs)
        return ca.Function("rti_steps", [x, p] + bar + data, rejected.call([x, p] + bar + data),
                           ["x", "p", "w_bar", "lam_w_bar", "lam_g_bar"] + list(self.prepare.name_out()),
                           ["w", "lam_w", "lam_g", "ok", "primal_violation", "dual_residual", "steps"])

    def fallback_stats(self) -> dict:
        """The stats of the fallback's full solve from its last call (empty before one)."""
        try:
            return self.fallback.stats()
        except RuntimeError:
            return {}

    def iterate(self, x, w_bar, lam_w_bar, lam_g_bar, t):
        """One RTI step (CasADi symbols or numbers): (w, lam_w, lam_g)."""
        return self.feedback(x, w_bar, lam_w_bar, lam_g_bar, *self.prepare(w_bar, lam_g_bar, t))

    def update(self, x, t, w_bar, lam_w_bar, lam_g_bar, full_solve, data=None):
        """The RTI step with its fallback, as symbols: a dict of the new ``x`` (plan), ``lam_x``,
        ``lam_g``, ``ok``, ``viol``, ``dual`` (KKT check at the measured state) and ``rti_step`` (the SQP
        steps to the accepted plan, at most RTI_MAX_STEPS; -1 when the least violated step's plan is held;
        0 when the full solve ran).  ``full_solve(x, w, lam_w, lam_g, t)`` is the full warm solve (an
        nlpsol call's outputs) run when no step passes and none is held; its point is checked against
        the strict bounds of the RH update.  ``data``:
        the QP of ``prepare`` made beforehand (symbols), else it is formed here."""
        nlp, nx, nw, ng = self.nlp, self.nlp.nx, self.nlp.nw, self.nlp.ng
        kkt = nlp.kkt_function()
        if data is None:
            w, lw, lg, accept, viol, dual = self.check(x, w_bar, lam_w_bar, lam_g_bar, t)
        else:
            w, lw, lg = self.feedback(x, w_bar, lam_w_bar, lam_g_bar, *data)
            viol, dual = kkt(w, nlp.parameter_vector(x, self.goal, t, w=w_bar), lw, lg)
            accept = checked(w, viol, dual, RTI_PRIMAL_TOL, RTI_DUAL_TOL)
        # the two outcomes as Functions of the same inputs, for a switch that runs only one
        xs, ts = ca.MX.sym("x", nx), ca.MX.sym("t")
        ws, lws, lgs = ca.MX.sym("w", nw), ca.MX.sym("lw", nw), ca.MX.sym("lg", ng)
        rs, rlw, rlg, rv, rd = (ca.MX.sym("w_rti", nw), ca.MX.sym("lw_rti", nw), ca.MX.sym("lg_rti", ng),
                                ca.MX.sym("viol"), ca.MX.sym("dual"))
        best = [ca.MX.sym("w_best", nw), ca.MX.sym("lw_best", nw), ca.MX.sym("lg_best", ng), ca.MX.sym("viol_best"),
                ca.MX.sym("dual_best")]  # the least violated step so far
        ins = [xs, ts, ws, lws, lgs, rs, rlw, rlg, rv, rd] + best
        sol = full_solve(xs, ws, lws, lgs, ts)
        fv, fd = kkt(sol["x"], nlp.parameter_vector(xs, self.goal, ts, w=ws), sol["lam_x"], sol["lam_g"])
        full = ca.Function("rti_fallback", ins, [sol["x"], sol["lam_x"], sol["lam_g"],
                                                 checked(sol["x"], fv, fd, KKT_PRIMAL_TOL, KKT_DUAL_TOL), fv, fd,
                                                 ca.MX(0)])
        self.fallback = full
        # after RTI_MAX_STEPS rejected steps: the least violated one's plan when its violation is at most
        # RTI_APPLY_TOL (the next update steps on from it), else the full solve
        held = ca.Function("rti_held", ins, best[:3] + [ca.MX(1)] + best[3:] + [ca.MX(-1)])
        rejected = ca.Function("rti_last", ins, ca.Function.conditional("rti_held_or_full", [full], held)(
            checked(best[0], best[3], best[4], RTI_APPLY_TOL, ca.inf), *ins))
        for steps in range(RTI_MAX_STEPS, 1, -1):  # a rejected step: another SQP step from it, at most
            # RTI_MAX_STEPS in all (each a linearisation and a QP)
            w2, lw2, lg2 = self.iterate(xs, rs, rlw, rlg, ts)
            v2, d2 = kkt(w2, nlp.parameter_vector(xs, self.goal, ts, w=ws), lw2, lg2)
            better = v2 < best[3]  # (a NaN is never better)
            kept = [ca.if_else(better, new, old) for new, old in zip((w2, lw2, lg2, v2, d2), best)]
            keep = ca.Function(f"rti_accept_{steps}", ins, [rs, rlw, rlg, ca.MX(1), rv, rd, ca.MX(steps)])
            outs = ca.Function.conditional(f"rti_or_more_{steps}", [rejected], keep)(
                checked(w2, v2, d2, RTI_PRIMAL_TOL, RTI_DUAL_TOL), xs, ts, ws, lws, lgs, w2, lw2, lg2, v2, d2, *kept)
            rejected = ca.Function(f"rti_step_{steps}", ins, outs)
        keep = ca.Function("rti_accept", ins, [rs, rlw, rlg, ca.MX(1), rv, rd, ca.MX(1)])
        first = ca.if_else(viol == viol, viol, ca.inf)  # a NaN violation: any later step is better
        outs = ca.Function.conditional("rti_or_full", [rejected], keep)(accept, x, t, w_bar, lam_w_bar, lam_g_bar,
                                                                        w, lw, lg, viol, dual, w, lw, lg, first, dual)
        return dict(zip(["x", "lam_x", "lam_g", "ok", "viol", "dual", "rti_step"], outs))


def linearisation(w, p, lam, outs) -> ca.Function:
    """``rti_linearise(w, p, lam_g) -> (g, dg/dw, grad f, H)``.  An SX graph without calls of other
    Functions is rebuilt with common subexpressions eliminated (the sailboat's: a quarter fewer
    instructions); one that calls a spline of gridded data or of an unsteady time-to-go field (2M
    coefficients) is not: CasADi's elimination then ran for minutes."""
    lin = ca.Function("rti_linearise", [w, p, lam], outs)
    if isinstance(w, ca.SX) and all(lin.instruction_id(k) != ca.OP_CALL for k in range(lin.n_instructions())):
        lin = ca.Function("rti_linearise", [w, p, lam], outs, {"cse": True})
    return lin


def convex_blocks(hess, nlp):
    """The Lagrangian's Hessian made positive definite stage by stage: each stage's dense block
    (x_k, u_k) plus s_k I, s_k = max(0, HESSIAN_MARGIN - min_i (H_ii - sum_j!=i |H_ij|)), the
    Gershgorin bound of its smallest eigenvalue.  The shift is per stage, not the whole matrix's, and
    only as large as that stage's own indefiniteness (here 1e-5 to 1e-3, against control curvatures of
    1e-3 to 1e-2).  ``casadi.convexify`` ("eigen-clip") would clip exactly, but CasADi 3.8.2's eigenvalue
    iteration fails ("Failure in convexification") on some of the sailboat's blocks."""
    blocks, start = [], 0
    for k in range(nlp.N + 1):
        size = nlp.nz + (nlp.nu if k < nlp.N else 0)
        block = ca.densify(hess[start:start + size, start:start + size])
        diag = ca.diag(block)
        rows = diag - (ca.sum2(ca.fabs(block)) - ca.fabs(diag))
        shift = ca.fmax(0, HESSIAN_MARGIN - ca.mmin(rows))
        blocks.append(block + shift * ca.DM.eye(size))
        start += size
    return ca.diagcat(*blocks)


def checked(w, viol, dual, primal_tol, dual_tol):
    """1 when w and the residuals are finite (NaN compares false) and within the bounds."""
    finite = ca.logic_and(ca.fabs(ca.sum1(w)) < ca.inf, ca.fabs(dual) < ca.inf)
    return ca.logic_and(finite, ca.logic_and(viol <= primal_tol, dual <= dual_tol))
