"""Equations of motion: a generic second-order system with nonlinear elements, and the
driveline built on it."""
