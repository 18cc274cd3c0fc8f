"""The fast evaluation of a network: generated straight-line Python over plain floats.

``Network.evaluate`` / ``rhs`` / ``active`` / ``outputs`` run through a ``Compiled`` copy of the
network's constants (``Network.recompile``: at the first evaluation and at every ``rhs`` call, i.e. at
the start of each integration segment; an unchanged copy keeps its generated code).  It computes the
numbers of the straightforward evaluation (``Network.evaluate_reference``: pressures -> flows ->
net_inflow -> forces over numpy arrays) with the same operations in the same order, so the two agree
to the last bit (with junctions: to their Newton's tolerance, which starts at the last root found):

* ``codegen`` writes the evaluation and the right-hand side of each tuple of slide signs as one
  function without loops (constants as exact literals, the state unpacked once); the laws of
  ``Orifice``, ``LutOrifice``, ``LaminarGap`` and ``PipeSegment`` are written out, other link kinds
  are called through their ``flow`` / ``force`` / ``friction_dp`` methods;
* a table (``LutOrifice``) is queried once per evaluation for its flow and force (the reference asks
  it twice);
* junctions (nodes of volume 0): the reference's Newton, its residual on the junctions' links only;
* the last evaluation is memoised by (t, y): the stick / release events of resting parts and the
  event handlers ask ``active`` at the same point again;
* the code objects are cached by their source text: a network built again with the same constants (the
  relief valve's ``transient.simulate``, once per run) does not compile again.

Signals are looked up in ``net.signals`` at every evaluation, constant ones (``inputs.Constant``) are
written as literals (``set_signal`` drops the compiled copy); a change of a part's or link's constants is
seen at the next ``rhs`` call or ``net.recompile()``.
"""
from __future__ import annotations

import math

import numpy as np

from valvelut.errors import CaseFailedError

from ..hydraulics import node_capacity
from ..inputs import Constant
from . import codegen
from .codegen import K_GAP, K_LUT, K_ORIFICE, K_OTHER, K_PIPE
from .links import LaminarGap, LutOrifice, Orifice, flow_rate_of_change


_CODE: dict = {}  # (source, name) -> code object: compiling the generated text costs ~1 ms per function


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
        # constant signals are written as literals (``Network.set_signal`` drops the compiled copy)
        self.constants = {n: float(sg(0.0)) for n, sg in net.signals.items() if type(sg) is Constant}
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
        self.memo = None
        # what the generated code depends on: a recompile with an equal spec keeps this one
        self.spec = (self.bnd, self.caps, self.cap_c, self.air, self.a0, self.patm, self.sources, self.links,
                     self.parts, self.pipes, js, sorted(self.constants.items()))
        self.namespace = {"sqrt": math.sqrt, "log10": math.log10, "dqdt": dqdt, "capacity": node_capacity}
        self.sources_text: list[str] = []
        self._ev = None
        self._jfun = None
        self.out_names = None
        self._rhs: dict = {}

    def _compile(self, src: str, name: str):
        self.sources_text.append(src)
        code = _CODE.get((src, name))
        if code is None:  # the same constants (a network built again, e.g. per transient) reuse the code object
            if len(_CODE) >= 512:
                _CODE.clear()
            code = _CODE[(src, name)] = compile(src, f"<network {name}>", "exec")
        exec(code, self.namespace)  # noqa: S102 - our own generated code
        return self.namespace[name]

    @property
    def source(self) -> str:
        """The generated code so far (``ev`` and the right-hand sides of the sign tuples used)."""
        if not self.js and self._ev is None:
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
                    lk.kc, lk.rho, lk.cos, lk.cd)
        if t is LutOrifice:
            return (K_LUT, j, lk.a, lk.b, True, part, lk.qf1, lk.block, lk.cleak, lk.tff and lk.rho_l > 0.0,
                    lk.rho_l, lk)
        if t is LaminarGap:
            return (K_GAP, j, lk.a, lk.b, False, None, lk.g)
        return (K_OTHER, j, lk.a, lk.b, bool(lk.force_on_part and part is not None), part, lk)

    # ---- evaluation -------------------------------------------------------------------------------
    def evaluate(self, t, yl):
        """(P, Q, dp/dt, h) as lists at (t, y) (y a list); memoised on the last (t, y)."""
        key = (t, tuple(yl))
        memo = self.memo
        if memo is not None and memo[0] == key:
            return memo[1]
        net = self.net
        sig = net.signals
        if self.js:
            out = self._evaluate_junctions(t, yl, sig)
        else:
            if self._ev is None:
                self._ev = self._compile(codegen.ev_source(self, self.namespace), "ev")
            out = self._ev(t, yl, sig)
        self.memo = (key, out)
        return out

    def outputs(self, t, y) -> dict:
        """``Network.outputs`` (same names, order and types) from one evaluation."""
        net = self.net
        if self.out_names is None:
            self.out_names = ([(f"p_{n}", k) for k, n in enumerate(net.node_names) if "." not in n],
                              [(f"q_{lk.name}", j) for j, lk in enumerate(net.links)],
                              [(f"q_{name}", name) for name, _ in net.sources],
                              [(f"x_{n}", f"v_{n}", f"h_{n}", i) for i, n in enumerate(net.part_names)])
        out_p, out_q, out_s, out_x = self.out_names
        P, Q, _, h = self.evaluate(t, np.asarray(y, dtype=float).tolist())
        f64 = np.float64
        out = {key: f64(P[k]) for key, k in out_p}
        out.update({key: f64(Q[j]) for key, j in out_q})
        for key, name in out_s:
            out[key] = net.signals[name](t)
        for kx, kv, kh, i in out_x:
            out[kx], out[kv], out[kh] = y[2 * i], y[2 * i + 1], f64(h[i])
        return out

    def _newton(self, t, pj, Q, resid, r):
        """The reference's Newton (``Network._solve_junctions``) from pj (r: its residual); ``resid(pv)``
        the junctions' inflows at pv.  The last ``resid`` call is at the returned pressures."""
        nj = len(pj)
        scale = 1e-12 + max(abs(q) for q in Q) if Q else 1.0
        if nj == 1:
            return self._newton1(t, pj[0], scale, resid, r[0])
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
        self.net._pj = np.array(pj)
        return pj

    def _newton1(self, t, p, scale, resid, r):
        """``_newton`` for one junction on floats (the 1 x 1 solve is the division -r / J: the same numbers)."""
        tol = 1e-13 * scale
        for _ in range(100):
            if abs(r) <= tol:
                break
            hh = 1e-6 * max(abs(p), 1e3)
            jac = (resid([p + hh])[0] - r) / hh
            if jac == 0.0:  # np.linalg.solve: singular
                raise CaseFailedError(f"network: the junction mass balance is singular at t = {t:.6g} s "
                                      "(a junction with no flowing link)")
            step = -r / jac
            lam = 1.0
            rmax = abs(r)
            for _ in range(30):
                r_new = resid([p + lam * step])[0]
                if abs(r_new) < rmax or lam < 1e-6:
                    break
                lam *= 0.5
            p = p + lam * step
            r = r_new
        self.net._pj = np.array([p])
        return [p]

    def _evaluate_junctions(self, t, yl, sig):
        if self._jfun is None:
            srcs = codegen.junction_sources(self, self.namespace)
            self._jfun = [self._compile(src, name) for src, name in zip(srcs, ("flows", "jsum", "jres", "tail"))]
        flows, jsum, jres, tail = self._jfun
        pj = self.net._pj
        P, Q, F = flows(t, yl, sig, pj.tolist() if isinstance(pj, np.ndarray) else list(pj))
        js = self.js

        def resid(pv):
            for k, pk in zip(js, pv):
                P[k] = pk
            return jres(t, yl, sig, P, Q, F)

        pj = self._newton(t, [P[k] for k in js], Q, resid, jsum(t, yl, sig, Q))
        for k, pk in zip(js, pj):
            P[k] = pk
        return tail(t, yl, sig, P, Q, F)

    # ---- right-hand side ----------------------------------------------------------------------------
    def rhs(self, signs):
        signs = [float(s) for s in signs]
        if not self.js:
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


dqdt = flow_rate_of_change  # the generated code's name for it (one home: links.flow_rate_of_change)
