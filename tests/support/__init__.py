"""Helpers shared by test files in different folders (tests/ is on sys.path: its conftest.py)."""
