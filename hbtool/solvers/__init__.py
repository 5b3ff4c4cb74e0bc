"""Solvers on generic mechanical systems: linear analysis, time domain, harmonic balance,
continuation, stability, and the driveline's linear rattle criterion."""
