"""``solve_ivp`` of the hybrid transient: scipy's loop with the per-step event checks on Python floats.

Public API (stable)::

    solve_ivp(fun, t_span, y0, method="LSODA", t_eval=None, events=None, **options) -> IvpResult
    IvpResult: t, y, t_events, y_events, nfev, njev, nlu, status, message, success (as scipy's)

``scipy.integrate.solve_ivp`` checks the events after every step with numpy on arrays of two or three
values (``find_active_events``): on the poppet's transient that is most of the integrator's cost per
step (~25 us of ~35 us with a cheap right-hand side).  This is the same loop - the same solver
(``scipy.integrate.LSODA``, ``BDF``, ...) taking the same steps, each event's root found by the same
``brentq`` (xtol = rtol = 4 eps) on the same dense output, the same samples and results - with that
check written on floats, so a transient is the same to the last bit (``tests/lumped/test_fast_query.py``).
It covers what ``valvelut.lumped.transient`` asks for: forward integration, terminal events (a
``terminal`` attribute that is true and a ``direction``), ``t_eval``; ``args``, ``dense_output``,
``vectorized`` and counted (non-terminal) events are scipy's own (``scipy.integrate.solve_ivp``).
"""
from __future__ import annotations

import numpy as np
from scipy import integrate

METHODS = {"RK23": integrate.RK23, "RK45": integrate.RK45, "DOP853": integrate.DOP853,
           "Radau": integrate.Radau, "BDF": integrate.BDF, "LSODA": integrate.LSODA}
MESSAGES = {0: "The solver successfully reached the end of the integration interval.",
            1: "A termination event occurred."}
EPS = float(np.finfo(float).eps)


class IvpResult:
    """What ``scipy.integrate.solve_ivp`` returns (its fields without ``sol``)."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


def _crossed(g0, g1, direction) -> bool:
    """scipy's ``find_active_events`` for one event: a zero between g0 and g1 in its direction."""
    up = g0 <= 0 and g1 >= 0
    down = g0 >= 0 and g1 <= 0
    return (up and direction > 0) or (down and direction < 0) or ((up or down) and direction == 0)


def _check_t_eval(t_eval, t0: float, tf: float):
    t_eval = np.asarray(t_eval)
    if t_eval.ndim != 1:
        raise ValueError("`t_eval` must be 1-dimensional.")
    if np.any(t_eval < t0) or np.any(t_eval > tf):
        raise ValueError("Values in `t_eval` are not within `t_span`.")
    if np.any(np.diff(t_eval) <= 0):
        raise ValueError("Values in `t_eval` are not properly sorted.")
    return t_eval


def _terminal_events(events) -> tuple[list, list]:
    events = [events] if callable(events) else list(events)
    for ev in events:
        if getattr(ev, "terminal", None) is not True:
            raise ValueError("valvelut.lumped.ivp.solve_ivp: terminal events only (terminal = True); "
                             "use scipy.integrate.solve_ivp for counted events")
    return events, [float(getattr(ev, "direction", 0)) for ev in events]


def _first_root(events, active, sol, t_old: float, t: float):
    """(index, time) of the earliest root among the active events (scipy's ``handle_events`` with every
    event terminal: all roots found, in order, then the earliest, the first of equal ones)."""
    from scipy.optimize import brentq

    roots = [brentq(lambda tt, ev=events[i]: ev(tt, sol(tt)), t_old, t, xtol=4 * EPS, rtol=4 * EPS)
             for i in active]
    k = min(range(len(roots)), key=roots.__getitem__)
    return active[k], np.float64(roots[k])


def solve_ivp(fun, t_span, y0, method="LSODA", t_eval=None, events=None, **options) -> IvpResult:
    """Integrate y' = fun(t, y) over t_span = (t0, tf), t0 < tf, stopping at the first terminal event (module doc)."""
    t0, tf = map(float, t_span)
    if not tf > t0:
        raise ValueError("valvelut.lumped.ivp.solve_ivp integrates forward only (t_span[1] > t_span[0])")
    solver_class = METHODS[method] if isinstance(method, str) else method
    if t_eval is not None:
        t_eval = _check_t_eval(t_eval, t0, tf)
        t_eval_i = 0
    solver = solver_class(fun, t0, y0, tf, vectorized=False, **options)
    ts, ys = ([t0], [y0]) if t_eval is None else ([], [])
    t_events = y_events = None
    if events is not None:
        events, dirs = _terminal_events(events)
        g = [ev(t0, y0) for ev in events]
        t_events, y_events = [[] for _ in events], [[] for _ in events]
    status = None
    while status is None:
        message = solver.step()
        if solver.status == "finished":
            status = 0
        elif solver.status == "failed":
            status = -1
            break
        t_old, t, y = solver.t_old, solver.t, solver.y
        sol = None
        if events:
            g_new = [ev(t, y) for ev in events]
            active = [i for i, d in enumerate(dirs) if _crossed(g[i], g_new[i], d)]
            if active:
                sol = solver.dense_output()
                i, te = _first_root(events, active, sol, t_old, t)
                t_events[i].append(te)
                y_events[i].append(sol(te))
                status = 1
                t = te
                y = sol(t)
            g = g_new
        if t_eval is None:
            ts.append(t)
            ys.append(y)
        else:
            t_eval_i_new = np.searchsorted(t_eval, t, side="right")
            t_eval_step = t_eval[t_eval_i:t_eval_i_new]
            if t_eval_step.size > 0:
                if sol is None:
                    sol = solver.dense_output()
                ts.append(t_eval_step)
                ys.append(sol(t_eval_step))
                t_eval_i = t_eval_i_new
    message = MESSAGES.get(status, message)
    if t_events is not None:
        t_events = [np.asarray(te) for te in t_events]
        y_events = [np.asarray(ye) for ye in y_events]
    if t_eval is None:
        ts = np.array(ts)
        ys = np.vstack(ys).T
    elif ts:
        ts = np.hstack(ts)
        ys = np.hstack(ys)
    return IvpResult(t=ts, y=ys, sol=None, t_events=t_events, y_events=y_events, nfev=solver.nfev,
                     njev=solver.njev, nlu=solver.nlu, status=status, message=message, success=status >= 0)
