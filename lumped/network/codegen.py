"""Straight-line Python for the evaluation of a network (``valvelut.lumped.network.fast``).

From a ``fast.Compiled`` (its flat constants) these write the source of

    ev(t, y, sig) -> (P, Q, dpdt, h)   lists, as ``Compiled.evaluate`` (``ev_source``; no junctions)
    rhs(t, y, sig) -> list             the right-hand side for one tuple of slide signs (``rhs_source``)
    flows / jres / tail                with junctions, around their Newton (``junction_sources``)

with every constant a name of the generated code's namespace (``const``: the text depends on the
structure only, one compile serves every network of that structure) and every sum in the reference's
order (so the numbers are the reference's to the last bit): no loop, no list indexing, no method call but the
tables' ``qf1``, other link kinds' ``flow`` / ``force``, signals and (with entrained air) the node
capacity.  ``source`` of a ``Compiled`` shows the generated text.
"""
from __future__ import annotations


from .links import PipeSegment

K_ORIFICE, K_LUT, K_GAP, K_PIPE, K_OTHER = range(5)  # the link kinds of ``fast.Compiled.links``


def const(ns: dict, v: float) -> str:
    """The name of a new constant of value v in the namespace ``ns`` of the generated code (``k0``, ``k1``, ...
    in the order the text is written): the text depends on the network's structure only, so that
    ``fast.Compiled`` compiles it once for every network of that structure (a fit varying a parameter
    builds many) - the same numbers as literals (a float read from a name is the float)."""
    n = ns.get("_nk", 0)
    ns["_nk"] = n + 1
    ns[f"k{n}"] = float(v)
    return f"k{n}"


def _sqrt_reg(dp: str) -> str:
    return f"({dp} / sqrt(sqrt({dp} * {dp} + 100.0)))"  # links.sqrt_reg1 (DP_REG = 10 Pa)


def _plus(ns: dict, k: float, term: str) -> str:
    """`` + k * term``, or nothing for k = 0 (the same number: adding 0.0 * a finite term changes no bit but a
    zero's sign)."""
    return f" + {const(ns, k)} * {term}" if k != 0.0 else ""


def _signal(c, name: str) -> str:
    """A signal's value at t: the literal of a constant one (``fast.Compiled.constants``), else its call."""
    v = c.constants.get(name)
    return const(c.namespace, v) if v is not None else f"sig[{name!r}](t)"


def _link_lines(c, L, ns) -> list[str]:
    kind, j, a, b = L[0], L[1], L[2], L[3]
    if kind == K_PIPE:
        return [f"q{j} = y{L[6]}"]
    out = [f"dp = p{a} - p{b}"]
    if kind == K_ORIFICE:
        if L[5] is None:  # links.Orifice.flow of a fixed orifice: (K dp) / root
            return out + [f"q{j} = {const(ns, L[13])} * dp / sqrt(sqrt(dp * dp + 100.0)){_plus(ns, L[12], 'dp')}"]
        out.append(f"s = {_sqrt_reg('dp')}")
        x = f"y{2 * L[5]}"
        xo = f"{const(ns, L[10])} - {x}" if L[9] else f"{x} - {const(ns, L[11])}"
        return out + [f"xo = {xo}",
                      "xo = 0.0 if 0.0 > xo else xo",  # max(xo, 0.0)
                      f"xo = {const(ns, L[10])} if {const(ns, L[10])} < xo else xo",  # min(., stroke_max)
                      f"a{j} = {const(ns, L[7])} + {const(ns, L[8])} * xo",
                      f"q{j} = {const(ns, L[6])} * a{j} * s{_plus(ns, L[12], 'dp')}"]
    if kind == K_LUT:
        ns[f"qf{j}"] = L[6]
        neg = ["qq, ff = 0.0, 0.0"] if L[7] else [f"qq, ff = qf{j}(x, -dp, 'quiet')", "qq, ff = -qq, -ff"]
        return out + [f"x = y{2 * L[5]}", "if x < 0.0:", "    x = 0.0",
                      "if dp >= 0.0:", f"    qq, ff = qf{j}(x, dp, 'quiet')", "else:"] + ["    " + s for s in neg] + [
                      f"q{j} = qq{_plus(ns, L[8], _sqrt_reg('dp'))}", f"f{j} = ff"]
    if kind == K_GAP:
        return out + [f"q{j} = {const(ns, L[6])} * dp"]
    ns[f"L{j}"] = L[6]
    x = f"y{2 * L[5]}" if L[5] is not None else "0.0"
    return out + [f"q{j} = L{j}.flow(dp, {x})"]


def _force_lines(L, ns) -> list[str]:
    kind, j, a, b, i = L[0], L[1], L[2], L[3], L[5]
    if kind == K_ORIFICE:
        return [f"if a{j} > 0.0:",
                f"    qo = q{j} - {const(ns, L[12])} * (p{a} - p{b})",
                f"    h{i} += -{const(ns, L[14])} * qo * qo * {const(ns, L[15])} / ({const(ns, L[16])} * a{j})"]
    if kind == K_LUT:
        out = [f"h{i} += f{j}"]
        if L[9]:
            ns[f"L{j}"] = L[11]
            out.append(f"h{i} -= {const(ns, L[10])} * dqdt(L{j}, y{2 * i}, p{a} - p{b}, y{2 * i + 1}, dpdt)")
        return out
    lk = L[6]
    out = [f"h{i} += L{j}.force(p{a} - p{b}, y{2 * i}, q{j})"]
    if getattr(lk, "tff", False) and lk.rho_l > 0.0:
        out.append(f"h{i} -= {const(ns, lk.rho_l)} * dqdt(L{j}, y{2 * i}, p{a} - p{b}, y{2 * i + 1}, dpdt)")
    return out


def _unpack(c, rest=()) -> list[str]:
    names = ", ".join(f"y{k}" for k in range(c.size))
    return [f"{names}, = y" if c.size == 1 else f"{names} = y"] + [f"y{2 * i + 1} = 0.0" for i in rest]


def _pressures(c) -> list[str]:
    out = [f"p{k} = {_signal(c, name)}" for k, name in c.bnd]
    out += [f"p{k} = y{iy}" for k, iy in c.caps]
    return out + [f"p{k} = pj[{m}]" for m, k in enumerate(c.js)]


def _inflow_terms(c, links, rows) -> dict:
    """The reference's sum for each node of ``rows``: sources, links in order, the parts' volumes."""
    terms: dict[int, list[str]] = {k: [] for k in rows}
    for name, k in c.sources:
        if k in terms:
            terms[k].append(f" + {_signal(c, name)}")
    for L in links:
        j, a, b = L[1], L[2], L[3]
        if a in terms:
            terms[a].append(f" - q{j}")
        if b in terms:
            terms[b].append(f" + q{j}")
    for i, _, _, full, *_r in c.parts:
        for k, area in full:
            if k in terms:
                terms[k].append(f" - {const(c.namespace, area)} * y{2 * i + 1}")
    return terms


def _rates_and_forces(c, ns, rates: bool = True) -> list[str]:
    """From the flows q_j to dp/dt of the capacities and the active forces h_i (``rates``: also the list dpdt
    of every node, which a right-hand side without a transient flow force does not need)."""
    out = []
    terms = _inflow_terms(c, c.links, [k for k, *_ in c.cap_c])
    for k, vol, bulk, wall, cap in c.cap_c:
        out.append(f"r = 0.0{''.join(terms[k])}")
        if c.air:
            out.append(f"d{k} = r / (capacity({const(ns, vol)}, {const(ns, bulk)}, {const(ns, c.a0)}, {const(ns, c.patm)}, p{k}) + {const(ns, wall)})")
        else:
            out.append(f"d{k} = r / {const(ns, cap)}")
    capset = {k for k, *_ in c.cap_c}
    if rates or any(_tff(L) for L in c.force_links):
        out.append("dpdt = [" + ", ".join(f"d{k}" if k in capset else "0.0" for k in range(c.nn)) + "]")
    for i, fc, areas, *_r in c.parts:
        out.append(f"h{i} = {const(ns, fc)}" + "".join(f" + {const(ns, area)} * p{k}" for k, area in areas))
    for L in c.force_links:
        out += _force_lines(L, ns)
    for i, _, _, _, f0, k, damp, *_r in c.parts:
        out.append(f"h{i} = h{i} - {const(ns, f0)} - {const(ns, k)} * y{2 * i} - {const(ns, damp)} * y{2 * i + 1}")
    return out


def _tff(L) -> bool:
    """The link's force on its part has a transient flow force term (it needs dp/dt of the nodes)."""
    if L[0] == K_LUT:
        return bool(L[9])
    if L[0] == K_OTHER:
        return bool(getattr(L[6], "tff", False) and L[6].rho_l > 0.0)
    return False


def _body(c, ns, rest=(), rates: bool = True) -> list[str]:
    """Statements from the state to h (the parts in ``rest`` at v = 0); no junctions."""
    out = _unpack(c, rest) + _pressures(c)
    for L in c.links:
        out += _link_lines(c, L, ns)
    return out + _rates_and_forces(c, ns, rates)


def _lists(c) -> tuple[str, str, str]:
    fl = ", ".join(f"a{L[1]}" if L[0] == K_ORIFICE and L[5] is not None else f"f{L[1]}" if L[0] == K_LUT else "None"
                   for L in c.links)
    return ("[" + ", ".join(f"p{k}" for k in range(c.nn)) + "]", "[" + ", ".join(f"q{L[1]}" for L in c.links) + "]",
            f"[{fl}]")


def _func(name: str, args: str, lines: list[str]) -> str:
    return f"def {name}({args}):\n" + "".join("    " + s + "\n" for s in lines)


def junction_sources(c, ns) -> tuple[str, str, str, str]:
    """Four functions for a network with junctions (their Newton runs between them, in ``fast``):

        flows(t, y, sig, pj) -> (P, Q, F)    every pressure and flow at the junction pressures pj
        jsum(t, y, sig, Q) -> [r_j]          the junctions' inflow from those flows
        jres(t, y, sig, P, Q, F) -> [r_j]    the junctions' links again at P (Q, F updated) and their inflow
        tail(t, y, sig, P, Q, F) -> (P, Q, dpdt, h)   from the flows of the last jres
    """
    P, Q, F = _lists(c)
    lines = _unpack(c) + _pressures(c)
    for L in c.links:
        lines += _link_lines(c, L, ns)
    flows = _func("flows", "t, y, sig, pj", lines + [f"return {P}, {Q}, {F}"])
    loads = [f"{P[1:-1]} = P" if c.nn > 1 else f"{P[1:-1]}, = P"]
    store = []
    for L in c.jlinks:
        store.append(f"Q[{L[1]}] = q{L[1]}")
        if L[0] == K_ORIFICE and L[5] is not None:
            store.append(f"F[{L[1]}] = a{L[1]}")
        elif L[0] == K_LUT:
            store.append(f"F[{L[1]}] = f{L[1]}")
    body = _unpack(c) + loads
    for L in c.jlinks:
        body += _link_lines(c, L, ns)
    terms = _inflow_terms(c, c.jlinks, c.js)
    jres = _func("jres", "t, y, sig, P, Q, F", body + store + [
        "return [" + ", ".join(f"0.0{''.join(terms[k])}" for k in c.js) + "]"])
    res0 = _unpack(c) + [f"q{L[1]} = Q[{L[1]}]" for L in c.jlinks]
    jsum = _func("jsum", "t, y, sig, Q", res0 + ["return [" + ", ".join(f"0.0{''.join(terms[k])}" for k in c.js) + "]"])
    tail = _unpack(c) + loads  # the last jres call was at the final junction pressures: Q and F hold its flows
    for L in c.links:
        tail.append(f"q{L[1]} = Q[{L[1]}]")
        if L[0] == K_ORIFICE and L[5] is not None:
            tail.append(f"a{L[1]} = F[{L[1]}]")
        elif L[0] == K_LUT:
            tail.append(f"f{L[1]} = F[{L[1]}]")
    tail += _rates_and_forces(c, ns) + [f"return {P}, {Q}, dpdt, [" + ", ".join(f"h{i}" for i in range(c.nparts)) + "]"]
    return flows, jsum, jres, _func("tail", "t, y, sig, P, Q, F", tail)


def _pipe_lines(c, ns) -> list[str]:
    """The rate of every pipe segment's flow, ``out[iy] = (p_a - p_b - dp_friction(q)) / inertance``."""
    out = []
    for m, j in enumerate(c.net.inertial):
        lk = c.net.links[j]
        iy = c.iq0 + m
        if type(lk) is not PipeSegment:
            ns[f"L{j}"] = lk
            out.append(f"o{iy} = (p{lk.a} - p{lk.b} - L{j}.friction_dp(y{iy})) / {const(ns, lk.inertance)}")
            continue
        q = f"y{iy}"
        out += [f"re = abs({q}) * {const(ns, lk.d)} / {const(ns, lk.area * lk.nu)}",
                "if re < 1e-9:",
                f"    fr = {const(ns, lk.r_lam)} * {q}",
                "else:",
                "    lam_l = 64.0 / re"]
        if lk.rough > 0.0:
            out.append(f"    lam_t = (-1.8 * log10({const(ns, (lk.rough / lk.d / 3.7) ** 1.11)} + 6.9 / re)) ** -2")
        else:
            out.append("    lam_t = 0.3164 * re ** -0.25")
        out += ["    lam = lam_t if lam_t > lam_l else lam_l",  # max(lam_l, lam_t)
                f"    fr = {const(ns, lk.k_dyn)} * (lam * {const(ns, lk.l_d)} + {const(ns, lk.zeta)}) * {q} * abs({q})",
                f"o{iy} = (p{lk.a} - p{lk.b} - fr) / {const(ns, lk.inertance)}"]
    return out


def ev_source(c, ns) -> str:
    lines = _body(c, ns)
    lines.append("return ([" + ", ".join(f"p{k}" for k in range(c.nn)) + "], ["
                 + ", ".join(f"q{L[1]}" for L in c.links) + "], dpdt, ["
                 + ", ".join(f"h{i}" for i in range(c.nparts)) + "])")
    return "def ev(t, y, sig):\n" + "".join("    " + s + "\n" for s in lines)


def rhs_source(c, ns, signs, name: str) -> str:
    rest = [i for i, s in enumerate(signs) if s == 0.0]
    lines = _body(c, ns, rest, rates=False) + _pipe_lines(c, ns)
    laws = [p.law for p in c.net.parts]
    outs = []
    for i, s in enumerate(signs):
        if s == 0.0:
            outs += ["0.0", "0.0"]
        else:
            outs += [f"y{2 * i + 1}", f"(h{i} - {const(ns, s * laws[i].dynamic_friction)}) / {const(ns, laws[i].mass)}"]
    outs += [f"d{k}" for k, *_ in c.cap_c]
    outs += [f"o{c.iq0 + m}" for m in range(len(c.net.inertial))]
    lines.append("return [" + ", ".join(outs) + "]")
    return f"def {name}(t, y, sig):\n" + "".join("    " + s + "\n" for s in lines)
