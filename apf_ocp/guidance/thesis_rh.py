"""Listing B.8's receding-horizon NLP (``hybrid.formulation = "thesis"``): free final time,
delta-v per step bounded, terminal constraint at the APF rollout's intermediate state."""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..model.discretization import parabolic_part, parabolic_stream_step
from ..errors import ScenarioError
from ..model.model import compile_model
from ..model.transcription import MultipleShooting
from ..world.vehicles import Motorboat
from .rh_update import RHUpdate


class ThesisRH(RHUpdate):
    """Listing B.8's NLP: free tf, delta-v per step bounded, terminal constraint at
    the APF's intermediate state (the APF rolled out, inside the update Function,
    in a current-free planner); cold-started every update, as the Listing."""

    warm_starts = False

    def __init__(self, scenario):
        tic = time.perf_counter()
        hyb = scenario.hybrid
        self.scenario = scenario
        if not isinstance(scenario.vehicle, Motorboat):
            raise ScenarioError('the "thesis" formulation is Listing B.8\'s motorboat', "hybrid.formulation",
                                scenario.source)
        stream = parabolic_part(scenario.current)
        if stream is None or not compile_model(scenario, knowledge_scale=hyb.knowledge_scale).steady:
            raise ScenarioError('the "thesis" formulation (Listing B.8) needs a steady parabolic stream',
                                "hybrid.formulation", scenario.source)
        self.apf_planner = compile_model(scenario, knowledge_scale=0.0)  # Listing B.8: U_max = 0 in its APF
        self.nx = 4
        h, vrm = stream.width, hyb.knowledge_scale * stream.u_max
        x, dv, dT, t = ca.SX.sym("x", 4), ca.SX.sym("dv", 2), ca.SX.sym("dT"), ca.SX.sym("t")
        x_next = parabolic_stream_step(x, dv[0] / dT, dv[1] / dT, dT, h, vrm)  # Listing B.8's EOM (steady)
        step = ca.Function("listing_b8_step", [x, dv, dT, t], [x_next])
        m = hyb.thesis_dv_max
        self.N = hyb.nodes
        self.nlp = MultipleShooting(step, 4, 2, self.N, lbu=[-m, -m], ubu=[m, m], t_min=1e-6, t_max=30.0,
                                    terminal="fixed", solver=hyb.solver, max_iter=hyb.max_iter, tol=1e-6)
        self.rollout = self._rollout_function()
        self.function = self._build_function()
        self.build_s = time.perf_counter() - tic

    def _rollout_function(self) -> ca.Function:
        """x -> states (4 x N+1): Listing B.8's APF(), K = apf.gain, |dv| <= thesis_dv_max, no current."""
        sc, hyb = self.scenario, self.scenario.hybrid
        x0 = ca.SX.sym("x", 4)
        xs = [x0]
        for _ in range(self.N):
            xk = xs[-1]
            dv = -sc.apf.gain * self.apf_planner.grad_phi(xk[:2]) - xk[2:4]
            n = ca.norm_2(dv)
            dv = ca.if_else(n > hyb.thesis_dv_max, dv * hyb.thesis_dv_max / n, dv)
            xs.append(self.apf_planner.planner_step(xk, dv / sc.apf.dt, sc.apf.dt, 0.0))  # a steady stream
        return ca.Function("listing_b8_apf", [x0], [ca.horzcat(*xs)], ["x"], ["states"])

    def parameters(self, x, t=0.0):
        return np.concatenate([x, np.asarray(self.rollout(x))[:, -1], [t]])

    def first_guess(self, x, t=0.0) -> np.ndarray:
        return np.zeros(self.nlp.nw)  # the update rolls out its own guess

    def _build_function(self) -> ca.Function:
        nlp, hyb = self.nlp, self.scenario.hybrid
        n = hyb.applied
        x, w_in, t = ca.MX.sym("x", 4), ca.MX.sym("w", nlp.nw), ca.MX.sym("t")
        lam_w_in, lam_g_in = ca.MX.sym("lam_w", nlp.nw), ca.MX.sym("lam_g", nlp.ng)
        roll = self.rollout(x)
        p = ca.vertcat(x, roll[:, -1], t)
        w0 = []  # the rollout as the guess: its states, its delta-v per step, T = N apf.dt
        T = self.N * self.scenario.apf.dt
        for k in range(self.N + 1):
            w0 += [roll[:, k], T]
            if k < self.N:
                w0.append(roll[2:4, k + 1] - roll[2:4, k])
        w0 = ca.vertcat(*w0)
        bounds = dict(p=p, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)

        def cold():
            return nlp.solver(x0=w0, **bounds)

        def applied_u(w):  # thrust = delta-v / step length, as Listing B.8 applies it
            dT = w[nlp.x_slice(0).stop] / self.N
            return ca.horzcat(*[w[nlp.u_slice(k)] / dT for k in range(n)])

        def applied_dt(w):
            return ca.DM.ones(n) * (w[nlp.x_slice(0).stop] / self.N)

        return self._compile(applied_u, applied_dt, p, w_in, lam_w_in, lam_g_in, x, t, cold, cold)
