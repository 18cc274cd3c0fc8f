"""Valves built from parts: moving parts, links, nodes (docs/networks.md).

``build.network(cfg, model)`` assembles the valve's network (the relief valve of the standard sections
is one such network); ``model.Network`` evaluates it; ``hybrid.simulate`` integrates it with stick/slip
and stops; ``steady.solve`` finds its steady states and ``steady.eigen`` linearises it.
"""
