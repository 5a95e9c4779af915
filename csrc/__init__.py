"""The hand-written C solver every generated kernel includes (isoride_solver.h)."""
