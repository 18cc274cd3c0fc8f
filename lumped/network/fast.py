"""The fast evaluation of a network's right-hand side: plain Python floats and lists, one pass.

``Network.evaluate`` / ``rhs`` / ``active`` / ``outputs`` run through a ``Compiled`` copy of the
network's constants (built by ``Network.recompile``: at the first evaluation and at every ``rhs``
call, i.e. at the start of each integration segment).  It computes the same numbers as the
straightforward evaluation (``Network.evaluate_reference``: pressures -> flows -> net_inflow ->
forces over numpy arrays), in the same order of operations, so the two agree to round-off:

* the state is read once as a list (no numpy scalars), index lists are precomputed;
* one pass over the links gives the flows and each node's net inflow; a table (``LutOrifice``) is
  queried once per evaluation for its flow and force (the reference asks it twice);
* the link laws of ``Orifice``, ``LutOrifice`` and ``LaminarGap`` are inlined (their constants read
  at compile time); any other link kind is called through its ``flow`` / ``force`` methods;
* junctions (nodes of volume 0) are solved on the links that touch them only;
* constant capacities (no entrained air) are precomputed;
* the last evaluation is memoised by (t, y): the stick / release events of resting parts and the
  event handlers ask ``active`` at the same point again.

Signals are looked up in ``net.signals`` at every evaluation (``set_signal`` needs no recompile); a
change of a part's or link's constants after the first evaluation needs ``net.recompile()``.
"""
from __future__ import annotations

import math

import numpy as np

from valvelut.errors import CaseFailedError

from ..forces import DP_REG
from ..hydraulics import node_capacity
from . import codegen
from .links import LaminarGap, LutOrifice, Orifice

DP2 = DP_REG * DP_REG
# link kinds of the compiled pass
K_ORIFICE, K_LUT, K_GAP, K_PIPE, K_OTHER = range(5)


class Compiled:
    """Flat constants of a ``Network`` and its evaluation (see module doc)."""

    def __init__(self, net):
        self.net = net
        self.nn = len(net.node_names)
        self.nparts = net.n_parts
        self.ip0, self.iq0, self.size = net.ip0, net.iq0, net.size
        self.bnd = [(k, net.node_names[k]) for k in net.boundaries]
        self.caps = [(k, net.ip0 + j) for j, k in enumerate(net.cap_nodes)]
        a0, patm = net.air
        self.air = a0 > 0.0
        self.cap_c = [(k, net.node_vol[k], net.node_bulk[k], net.node_wall[k],
                       (node_capacity(net.node_vol[k], net.node_bulk[k], a0, patm, 0.0) + net.node_wall[k]))
                      for k in net.cap_nodes]
        self.a0, self.patm = a0, patm
        self.sources = list(net.sources)
        iq = {j: net.iq0 + m for m, j in enumerate(net.inertial)}
        self.links = [self._link(j, lk, iq.get(j)) for j, lk in enumerate(net.links)]
        self.parts = []
        for i, prt in enumerate(net.parts):
            law = prt.law
            self.parts.append((i, prt.f_const, list(prt.areas), list(prt.areas) + list(prt.displaced),
                               law.preload, law.stiffness, law.damping, law.mass, law.dynamic_friction))
        self.force_links = [L for L in self.links if L[4]]
        self.pipes = [(self.iq0 + m, net.links[j].a, net.links[j].b, net.links[j].friction_dp, net.links[j].inertance)
                      for m, j in enumerate(net.inertial)]
        js = list(net.junctions)
        self.js = js
        jset = set(js)
        self.jlinks = [L for L in self.links if L[2] in jset or L[3] in jset]
        self.jsources = [(name, k) for name, k in self.sources if k in jset]
        self.jparts = [(i, [(k, a) for k, a in full if k in jset]) for (i, _, _, full, *_r) in self.parts]
        self.jparts = [(i, lst) for i, lst in self.jparts if lst]
        self.memo = None
        # what the generated code depends on: a recompile with an equal spec keeps this one
        self.spec = (self.bnd, self.caps, self.cap_c, self.air, self.a0, self.patm, self.sources, self.links,
                     self.parts, self.pipes, js)
        self.generated = not js  # straight-line code (``codegen``); junctions: the loops below
        self.namespace = {"sqrt": math.sqrt, "log10": math.log10, "dqdt": dqdt, "capacity": node_capacity}
        self.sources_text: list[str] = []
        self._ev = None
        self._rhs: dict = {}

    def _compile(self, src: str, name: str):
        self.sources_text.append(src)
        exec(compile(src, f"<network {name}>", "exec"), self.namespace)  # noqa: S102 - our own generated code
        return self.namespace[name]

    @property
    def source(self) -> str:
        """The generated code so far (``ev`` and the right-hand sides of the sign tuples used)."""
        if self.generated and self._ev is None:
            self._ev = self._compile(codegen.ev_source(self, self.namespace), "ev")
        return "\n".join(self.sources_text)

    @staticmethod
    def _link(j, lk, iy=None):
        """(kind, j, a, b, force?, part, consts...) of one link (iy: a pipe segment's state index)."""
        part = lk.part
        if lk.inertial:
            return (K_PIPE, j, lk.a, lk.b, False, None, iy)
        t = type(lk)
        if t is Orifice:
            moving = part is not None
            return (K_ORIFICE, j, lk.a, lk.b, lk.force_on_part, part if moving else None,
                    lk.k, lk.area0, math.pi * lk.d, lk.down, lk.stroke_max, lk.overlap, lk.kbyp,
                    lk.k * lk.area0, lk.rho, lk.cos, lk.cd)
        if t is LutOrifice:
            return (K_LUT, j, lk.a, lk.b, True, part, lk.qf1, lk.block, lk.cleak, lk.tff and lk.rho_l > 0.0,
                    lk.rho_l, lk)
        if t is LaminarGap:
            return (K_GAP, j, lk.a, lk.b, False, None, lk.g)
        return (K_OTHER, j, lk.a, lk.b, bool(lk.force_on_part and part is not None), part, lk)

    # ---- one link ---------------------------------------------------------------------------------
    @staticmethod
    def _flow(L, dp, yl):
        """(q, force or None) of an algebraic link at drop dp."""
        kind = L[0]
        if kind == K_ORIFICE:
            s = dp / math.sqrt(math.sqrt(dp * dp + DP2))
            if L[5] is None:
                return L[13] * s + L[12] * dp, None
            x = yl[2 * L[5]]
            xo = (L[10] - x) if L[9] else (x - L[11])
            a = L[7] + L[8] * min(max(xo, 0.0), L[10])
            return L[6] * a * s + L[12] * dp, a
        if kind == K_LUT:
            x = yl[2 * L[5]]
            if x < 0.0:
                x = 0.0
            if dp >= 0.0:
                q, f = L[6](x, dp, "quiet")
            elif L[7]:
                q, f = 0.0, 0.0
            else:
                q, f = L[6](x, -dp, "quiet")
                q, f = -q, -f
            return q + L[8] * (dp / math.sqrt(math.sqrt(dp * dp + DP2))), f
        if kind == K_GAP:
            return L[6] * dp, None
        lk = L[6]
        x = yl[2 * L[5]] if L[5] is not None else 0.0
        return lk.flow(dp, x), None

    def _flows(self, links, yl, P, Q, F):
        flow = self._flow
        for L in links:
            if L[0] == K_PIPE:
                Q[L[1]] = yl[L[6]]
            else:
                Q[L[1]], F[L[1]] = flow(L, P[L[2]] - P[L[3]], yl)

    def _inflow(self, t, yl, Q, rows=None):
        """Net inflow of every node (rows None) or of the junctions (their links, sources and parts)."""
        r = [0.0] * self.nn
        sig = self.net.signals
        for L in (self.links if rows is None else self.jlinks):
            q = Q[L[1]]
            r[L[2]] -= q
            r[L[3]] += q
        for name, k in (self.sources if rows is None else self.jsources):
            r[k] += sig[name](t)
        if rows is None:
            for i, _, _, full, *_r in self.parts:
                v = yl[2 * i + 1]
                if v != 0.0:
                    for k, area in full:
                        r[k] -= area * v
        else:
            for i, lst in self.jparts:
                v = yl[2 * i + 1]
                if v != 0.0:
                    for k, area in lst:
                        r[k] -= area * v
        return r

    # ---- evaluation -------------------------------------------------------------------------------
    def evaluate(self, t, yl):
        """(P, Q, dp/dt, h) as lists at (t, y) (y a list); memoised on the last (t, y)."""
        key = (t, tuple(yl))
        memo = self.memo
        if memo is not None and memo[0] == key:
            return memo[1]
        net = self.net
        sig = net.signals
        if self.generated:
            if self._ev is None:
                self._ev = self._compile(codegen.ev_source(self, self.namespace), "ev")
            out = self._ev(t, yl, sig)
            self.memo = (key, out)
            return out
        P = [0.0] * self.nn
        for k, name in self.bnd:
            P[k] = sig[name](t)
        for k, iy in self.caps:
            P[k] = yl[iy]
        nl = len(self.links)
        Q = [0.0] * nl
        F = [None] * nl
        if self.js:
            for k, pk in zip(self.js, net._pj.tolist() if isinstance(net._pj, np.ndarray) else net._pj):
                P[k] = pk
        self._flows(self.links, yl, P, Q, F)
        if self.js:
            self._junctions(t, yl, P, Q, F)
        r = self._inflow(t, yl, Q)
        dpdt = [0.0] * self.nn
        if self.air:
            a0, patm = self.a0, self.patm
            for k, vol, bulk, wall, _ in self.cap_c:
                dpdt[k] = r[k] / (node_capacity(vol, bulk, a0, patm, P[k]) + wall)
        else:
            for k, _, _, _, c in self.cap_c:
                dpdt[k] = r[k] / c
        h = self._forces(yl, P, Q, F, dpdt)
        out = (P, Q, dpdt, h)
        self.memo = (key, out)
        return out

    def _forces(self, yl, P, Q, F, dpdt):
        h = []
        for _i, fc, areas, *_r in self.parts:
            f = fc
            for k, area in areas:
                f += area * P[k]
            h.append(f)
        for L in self.force_links:
            kind, j, a, b, _, i = L[:6]
            x = yl[2 * i]
            if kind == K_ORIFICE:
                ar = F[j]
                if ar > 0.0:
                    qo = Q[j] - L[12] * (P[a] - P[b])
                    h[i] += -L[14] * qo * qo * L[15] / (L[16] * ar)
                else:
                    h[i] += 0.0
            elif kind == K_LUT:
                h[i] += F[j]
                if L[9]:
                    h[i] -= L[10] * dqdt(L[11], x, P[a] - P[b], yl[2 * i + 1], dpdt)
            else:
                lk = L[6]
                dp = P[a] - P[b]
                h[i] += lk.force(dp, x, Q[j])
                if getattr(lk, "tff", False) and lk.rho_l > 0.0:
                    h[i] -= lk.rho_l * dqdt(lk, x, dp, yl[2 * i + 1], dpdt)
        for i, _, _, _, f0, k, c, *_r in self.parts:
            h[i] = h[i] - f0 - k * yl[2 * i] - c * yl[2 * i + 1]
        return h

    def _junctions(self, t, yl, P, Q, F):
        """Newton on the junction pressures (the reference's iteration, on the junctions' links only)."""
        js = self.js
        nj = len(js)
        pj = [P[k] for k in js]
        jl = self.jlinks

        def resid(pv):
            for k, pk in zip(js, pv):
                P[k] = pk
            self._flows(jl, yl, P, Q, F)
            r = self._inflow(t, yl, Q, rows=js)
            return [r[k] for k in js]

        scale = 1e-12 + max(abs(q) for q in Q) if Q else 1.0
        r = resid(pj)
        for _ in range(100):
            if max(abs(v) for v in r) <= 1e-13 * scale:
                break
            jac = np.empty((nj, nj))
            for c in range(nj):
                hh = 1e-6 * max(abs(pj[c]), 1e3)
                pp = list(pj)
                pp[c] += hh
                rp = resid(pp)
                for rr in range(nj):
                    jac[rr, c] = (rp[rr] - r[rr]) / hh
            try:
                step = np.linalg.solve(jac, -np.asarray(r)).tolist()
            except np.linalg.LinAlgError:
                raise CaseFailedError(f"network: the junction mass balance is singular at t = {t:.6g} s "
                                      "(a junction with no flowing link)") from None
            lam = 1.0
            rmax = max(abs(v) for v in r)
            for _ in range(30):
                r_new = resid([p + lam * s for p, s in zip(pj, step)])
                if max(abs(v) for v in r_new) < rmax or lam < 1e-6:
                    break
                lam *= 0.5
            pj = [p + lam * s for p, s in zip(pj, step)]
            r = r_new
        for k, pk in zip(js, pj):
            P[k] = pk
        self._flows(jl, yl, P, Q, F)
        self.net._pj = np.array(pj)

    # ---- right-hand side ----------------------------------------------------------------------------
    def rhs(self, signs):
        signs = [float(s) for s in signs]
        if self.generated:
            return self._rhs_generated(tuple(signs))
        rest = [i for i, s in enumerate(signs) if s == 0.0]
        slide = [(i, s * law.dynamic_friction, law.mass) for i, (s, law) in
                 enumerate(zip(signs, (p.law for p in self.net.parts))) if s != 0.0]
        caps = [(self.ip0 + j, k) for j, (k, *_r) in enumerate(self.cap_c)]
        pipes = self.pipes
        size = self.size
        net = self.net
        evaluate = self.evaluate

        def fun(t, y):
            net.nfev += 1
            yl = y.tolist() if isinstance(y, np.ndarray) else [float(v) for v in y]
            for i in rest:
                yl[2 * i + 1] = 0.0
            P, Q, dpdt, h = evaluate(t, yl)
            out = [0.0] * size
            for i, sfd, m in slide:
                out[2 * i] = yl[2 * i + 1]
                out[2 * i + 1] = (h[i] - sfd) / m
            for iy, k in caps:
                out[iy] = dpdt[k]
            for iy, a, b, fdp, inert in pipes:
                out[iy] = (P[a] - P[b] - fdp(yl[iy])) / inert
            return np.array(out)

        return fun

    def _rhs_generated(self, signs):
        fn = self._rhs.get(signs)
        if fn is None:
            name = f"rhs{len(self._rhs)}"
            fn = self._rhs[signs] = self._compile(codegen.rhs_source(self, self.namespace, signs, name), name)
        net = self.net

        def fun(t, y):
            net.nfev += 1
            return np.array(fn(t, y.tolist() if isinstance(y, np.ndarray) else [float(v) for v in y], net.signals))

        return fun


def dqdt(lk, x, dp, v, dpdt):
    """dq/dt of a link's flow along the motion (x' = v) and the nodes' pressure rates (the reference's
    central differences: ``Network._dqdt``)."""
    hx = 1e-7 * max(abs(x), 1e-4)
    dq = (lk.flow(dp, x + hx) - lk.flow(dp, max(x - hx, 0.0))) / (x + hx - max(x - hx, 0.0)) * v
    if dpdt is not None:
        hp = 1e-6 * max(abs(dp), 1e4)
        dq += (lk.flow(dp + hp, x) - lk.flow(dp - hp, x)) / (2 * hp) * (dpdt[lk.a] - dpdt[lk.b])
    return dq
