"""Lumped quasi-dynamic poppet model driven by CFD look-up tables or the seed papers' formulas."""
