"""Package data: the shipped valve definitions, their data of record, the OpenFOAM case template (valvelut.paths)."""
