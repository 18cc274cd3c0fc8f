"""valvelut: valve geometry -> OpenFOAM look-up tables -> lumped poppet model -> closed loop with data."""
__version__ = "0.1.0"
