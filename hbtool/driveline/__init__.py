"""The driveline built on the generic solvers: everything that knows the six-inertia model.

Data flows one way: :mod:`hbtool.model` (descriptions) -> :mod:`hbtool.eom.driveline`
(equations of motion) -> :mod:`hbtool.solvers` (generic) -> here (case -> system, mesh
metrics by element, the HB case driver, the linear driveline analysis, the linear rattle
criterion's case adapter and studies) -> :mod:`hbtool.analysis`, :mod:`hbtool.study`,
:mod:`hbtool.cli`.
"""
