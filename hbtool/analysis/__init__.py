"""Analyses built on the generic solvers: frequency-response curves of generic systems and
the driveline's engine-speed sweeps, maps and studies."""
