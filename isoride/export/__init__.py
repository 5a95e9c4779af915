"""Exports into other tools: python-control and SciPy state-space systems, FMI 2.0 FMUs."""
