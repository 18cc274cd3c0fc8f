"""Package data: the committed look-up tables (valvelut.paths)."""
