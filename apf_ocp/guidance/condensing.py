"""The real-time iteration's QP in its two forms: HPIPM's stage-structured QP, or the same QP
condensed onto the controls and solved by a dense active-set solver (DAQP).

Both forms split the same way: ``prepare(g, J, grad f, H, w_bar) -> (mats, vecs)`` forms the QP at
the linearisation point, without the measurement, as two packed vectors (the matrices' nonzeros and
the vectors), and ``solve(mats, vecs, dx, lam_w_bar, lam_g_bar) -> (d, lam_w, lam_g)`` solves it for
the measured state's offset dx = x - x_bar_0 (the initial-state rows' bound shift) and returns the
step and the multipliers of the full QP

    min 1/2 d'Hd + grad f'd   s.t.   lbg - g <= J d <= ubg - g,   lbw - w_bar <= d <= ubw - w_bar.

**Condensing** (:class:`CondensedQP`, fixed-horizon NLPs whose z_0 the initial rows pin: z_0 =
[x_0; u_{-1}]).  The gap rows z_{k+1} - F(z_k, u_k) = 0 have the identity on z_{k+1}, so their
linearisation is dz_{k+1} = A_k dz_k + B_k du_k + c_k (A_k = -dg/dz_k, B_k = -dg/du_k, c_k = -g),
from dz_0 = -g_0 + [dx; 0]: every dz is affine in the controls' step du (N nu values) and dx,
d = T du + t_0 + Phi dx.  The QP in du has H_c = T'HT, g_c = T'(H(t_0 + Phi dx) + grad f), the
path, island and terminal rows J_R d and the finite state bounds as its rows, the control bounds
as its bounds: N nu = 24 variables for the sailboat instead of 87, dense, which DAQP (a dual
active-set method, exact at its solution) solves in a few microseconds where HPIPM's interior point
took 9-16 iterations of 30 us each with the generic BLASFEO of CasADi's wheel.  Only dx enters
after the preparation: g_c, the rows' bounds and t are affine in it (G = T'H Phi and P, made in
the preparation).  The multipliers of the eliminated rows (initial state and gaps) come back from
the QP's stationarity in z, H d + grad f + J'lam_g + lam_w = 0, solved backwards from z_N (the
identity blocks on z_{k+1} make it a recursion), so that the step's KKT check and the next warm
start see the same multipliers as the full QP's.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np


def pack(parts) -> ca.MX:
    """The nonzeros of each MX in ``parts``, stacked into one column."""
    return ca.vertcat(*[p.nz[:] if p.nnz() else type(p)(0, 1) for p in parts])


def unpack(vector, sparsities) -> list:
    """The MX of each sparsity, read in order from ``vector`` (inverse of :func:`pack`)."""
    out, start = [], 0
    for sp in sparsities:
        out.append(ca.MX(sp, vector[start:start + sp.nnz()]) if sp.nnz() else ca.MX(sp))
        start += sp.nnz()
    return out


def condensable(nlp, initial_rows) -> bool:
    """True when the initial rows pin z_0's state and carried control, z_0[:nx + n_prev] (the rest of z_0, a
    free final time T_0, stays a variable of the condensed QP)."""
    return list(initial_rows) == list(range(nlp.x_slice(0).start, nlp.x_slice(0).start + nlp.nx + nlp.n_prev))


class CondensedQP:
    """The RTI's QP condensed onto the controls (module docstring), solved by ``qpsol`` (dense)."""

    def __init__(self, nlp, stage_rows, initial_rows, j_sp, h_sp, qpsol="daqp"):
        N, nz, nx = nlp.N, nlp.nz, nlp.nx
        self.nlp, self.j_sp, self.h_sp = nlp, j_sp, h_sp
        self.gaps = [list(stage_rows[k][:nz]) for k in range(N)]
        eliminated = set(initial_rows) | {r for rows in self.gaps for r in rows}
        self.initial = list(initial_rows)
        self.z = [list(range(nlp.x_slice(k).start, nlp.x_slice(k).start + nz)) for k in range(N + 1)]
        self.u = [list(range(nlp.u_slice(k).start, nlp.u_slice(k).stop)) for k in range(N)]
        # the variables: z_0's free part (T_0 of a free final time) and the controls
        self.free = self.z[0][len(self.initial):]
        self.variables = self.free + [i for uk in self.u for i in uk]
        # the finite state bounds as rows, but z_0's (pinned or a variable) and those of z_k's copies past
        # x_k, the carried u_{k-1} and T_k (= u_{k-1}, T_0 by the gaps: redundant rows, degenerate multipliers)
        self.bounded = [zk[i] for zk in self.z[1:] for i in range(nx)
                        if math.isfinite(nlp.lbw[zk[i]]) or math.isfinite(nlp.ubw[zk[i]])]
        self.stage_cons = [[r for r in stage_rows[k][nz if k < N else 0:] if r not in eliminated] for k in range(N + 1)]
        self.rows = [r for rows in self.stage_cons for r in rows]  # path, island, terminal rows
        self.n_u, self.m = len(self.variables), len(self.rows) + len(self.bounded)
        for k in range(N):  # dg/dz_{k+1} of a gap row is the identity (transcription: z_{k+1} - F)
            block = ca.DM(j_sp, 1.0)[self.gaps[k], self.z[k + 1]].sparsity()
            if block.nnz() != nz or not block.is_diag():
                raise ValueError("the gap rows need the identity on z_{k+1} to be condensed")
        self.qp = ca.conic("rti_condensed_qp", qpsol, {"h": ca.Sparsity.dense(self.n_u, self.n_u),
                                                      "a": ca.Sparsity.dense(self.m, self.n_u)},
                           {"error_on_fail": False})
        nU, m = self.n_u, self.m
        self.mat_sp = [ca.Sparsity.dense(nU, nU), ca.Sparsity.dense(m, nU), ca.Sparsity.dense(nU, nx),
                       ca.Sparsity.dense(m, nx), ca.Sparsity.dense(nlp.nw, nU), ca.Sparsity.dense(nlp.nw, nx),
                       h_sp, j_sp]
        self.vec_sp = [ca.Sparsity.dense(n, 1) for n in (nU, m, m, nU, nU, nlp.nw, nlp.nw)]

    def prepare(self, gv, jv, gf, hv, wb):
        """(mats, vecs): H_c, A_c, G, P, T, Phi, H, J and g_c0, the rows' bounds at dx = 0, the
        controls' bounds, t_0, grad f."""
        nlp, N, nz, nu, nx = self.nlp, self.nlp.N, self.nlp.nz, self.nlp.nu, self.nlp.nx
        nU, S, nF, nP = self.n_u, type(jv), len(self.free), len(self.initial)
        T0 = ca.DM.zeros(nz, nU)
        for i in range(nF):
            T0[nP + i, i] = 1.0
        Tz, tz = [S(T0)], [ca.vertcat(-gv[self.initial], S.zeros(nF))]
        Phi = [ca.vertcat(S.eye(nx), S.zeros(nz - nx, nx))]
        for k in range(N):
            A = -ca.densify(jv[self.gaps[k], self.z[k]])
            B = -ca.densify(jv[self.gaps[k], self.u[k]])
            select = ca.horzcat(S.zeros(nz, nF + k * nu), B, S.zeros(nz, (N - k - 1) * nu))
            Tz.append(ca.mtimes(A, Tz[k]) + select)
            tz.append(ca.mtimes(A, tz[k]) - gv[self.gaps[k]])
            Phi.append(ca.mtimes(A, Phi[k]))
        # stage by stage: H and the rows are block-diagonal over the stages (z_k, u_k)
        Hc, gc0, G, JT, JP, Jt, blocks = 0, 0, 0, [], [], [], []
        for k in range(N + 1):
            span = self.z[k] + (self.u[k] if k < N else [])
            if k < N:
                E = ca.DM.zeros(nu, nU)
                E[:, nF + k * nu:nF + (k + 1) * nu] = ca.DM.eye(nu)
                Tk, tk, Pk = ca.vertcat(Tz[k], E), ca.vertcat(tz[k], ca.DM.zeros(nu)), ca.vertcat(Phi[k], ca.DM.zeros(nu, nx))
            else:
                Tk, tk, Pk = Tz[k], tz[k], Phi[k]
            blocks.append((Tk, tk, Pk))
            HkT = ca.mtimes(ca.densify(hv[span, span]), Tk)
            Hc = Hc + ca.mtimes(Tk.T, HkT)
            gc0 = gc0 + ca.mtimes(HkT.T, tk) + ca.mtimes(Tk.T, gf[span])
            G = G + ca.mtimes(HkT.T, Pk)
            if self.stage_cons[k]:
                Jk = ca.densify(jv[self.stage_cons[k], span])
                JT.append(ca.mtimes(Jk, Tk))
                JP.append(ca.mtimes(Jk, Pk))
                Jt.append(ca.mtimes(Jk, tk))
        T = ca.vertcat(*[b[0] for b in blocks])
        t0 = ca.vertcat(*[b[1] for b in blocks])
        Pw = ca.vertcat(*[b[2] for b in blocks])
        Ac = ca.vertcat(*JT, T[self.bounded, :])
        P = ca.vertcat(*JP, Pw[self.bounded, :])
        JRt = ca.vertcat(*Jt)
        lbw, ubw, lbg, ubg = (ca.DM(v) for v in (nlp.lbw, nlp.ubw, nlp.lbg, nlp.ubg))
        offset = ca.vertcat(gv[self.rows] + JRt, wb[self.bounded] + t0[self.bounded])
        lbc0 = ca.vertcat(lbg[self.rows], lbw[self.bounded]) - offset
        ubc0 = ca.vertcat(ubg[self.rows], ubw[self.bounded]) - offset
        v = self.variables
        lbu, ubu = lbw[v] - wb[v], ubw[v] - wb[v]
        mats = pack([ca.densify(Hc), ca.densify(Ac), ca.densify(G), ca.densify(P), ca.densify(T),
                     ca.densify(Pw), hv, jv])
        return mats, pack([ca.densify(v) for v in (gc0, lbc0, ubc0, lbu, ubu, t0, gf)])

    def solve(self, mats, vecs, dx, lam_w_bar, lam_g_bar):
        """(d, lam_w, lam_g) of the full QP at the measured offset dx (module docstring)."""
        nlp, N = self.nlp, self.nlp.N
        Hc, Ac, G, P, T, Pw, hv, jv = unpack(mats, self.mat_sp)
        gc0, lbc0, ubc0, lbu, ubu, t0, gf = unpack(vecs, self.vec_sp)
        shift = ca.mtimes(P, dx)
        nR = len(self.rows)
        # the QP's own start: the shifted multipliers of its rows and bounds (an active-set guess)
        lam_a0 = ca.vertcat(lam_g_bar[self.rows], lam_w_bar[self.bounded])
        lam_x0 = lam_w_bar[self.variables]
        sol = self.qp(h=Hc, g=gc0 + ca.mtimes(G, dx), a=Ac, lba=lbc0 - shift, uba=ubc0 - shift, lbx=lbu, ubx=ubu,
                      lam_x0=lam_x0, lam_a0=lam_a0)
        du, lam_x, lam_a = sol["x"], sol["lam_x"], sol["lam_a"]
        d = ca.mtimes(T, du) + t0 + ca.mtimes(Pw, dx)
        lam_w, lam_g = ca.MX.zeros(nlp.nw), ca.MX.zeros(nlp.ng)
        lam_w[self.variables] = lam_x
        lam_w[self.bounded] = lam_a[nR:]
        lam_g[self.rows] = lam_a[:nR]
        # the eliminated rows' multipliers from stationarity in z, backwards from z_N
        r = ca.mtimes(hv, d) + gf + ca.mtimes(jv.T, lam_g) + lam_w
        after = ca.MX.zeros(self.nlp.nz)  # J[gap_k, z_k]' lam_gap_k, 0 past the last stage
        for k in range(N, -1, -1):
            lam = -(r[self.z[k]] + after)
            if k > 0:
                lam_g[self.gaps[k - 1]] = lam
            else:  # z_0's pinned part (its free part is the QP's own, stationary already)
                lam_g[self.initial] = lam[:len(self.initial)]
            if k > 0:
                after = ca.mtimes(jv[self.gaps[k - 1], self.z[k - 1]].T, lam)
        return d, lam_w, lam_g


class StageQP:
    """The RTI's QP as HPIPM's stage-structured OCP QP (rows in HPIPM's order) or, without HPIPM,
    ``qpsol`` on the same sparse QP."""

    def __init__(self, nlp, order, initial_rows, j_sp, h_sp, qpsol, options):
        self.nlp, self.order, self.initial = nlp, list(order), list(initial_rows)
        a_sp = ca.DM(j_sp, 1.0)[self.order, :].sparsity()
        self.qp = ca.conic("rti_qp", qpsol, {"h": h_sp, "a": a_sp}, options)
        self.mat_sp = [h_sp, a_sp]
        self.vec_sp = [ca.Sparsity.dense(n, 1) for n in (nlp.nw, nlp.ng, nlp.ng, nlp.nw, nlp.nw)]

    def prepare(self, gv, jv, gf, hv, wb):
        nlp, order = self.nlp, self.order
        lbg, ubg = ca.DM(nlp.lbg)[order], ca.DM(nlp.ubg)[order]
        mats = pack([hv, jv[order, :]])
        vecs = pack([gf, lbg - gv[order], ubg - gv[order], ca.DM(nlp.lbw) - wb, ca.DM(nlp.ubw) - wb])
        return mats, vecs

    def solve(self, mats, vecs, dx, lam_w_bar, lam_g_bar):
        nlp, order = self.nlp, self.order
        H, A = unpack(mats, self.mat_sp)
        gf, lba, uba, lbd, ubd = unpack(vecs, self.vec_sp)
        position = {r: i for i, r in enumerate(order)}
        shift = ca.DM.zeros(nlp.ng, nlp.nx)  # the initial-state rows' bound shift dx, in QP row order
        for i, r in enumerate(self.initial[:nlp.nx]):
            shift[position[r], i] = 1.0
        moved = ca.mtimes(shift, dx)
        sol = self.qp(h=H, g=gf, a=A, lba=lba + moved, uba=uba + moved, lbx=lbd, ubx=ubd,
                      x0=ca.DM.zeros(nlp.nw), lam_x0=lam_w_bar, lam_a0=lam_g_bar[order])
        return sol["x"], sol["lam_x"], sol["lam_a"][list(np.argsort(order))]
