"""The six-inertia driveline: inertias, gear radii, shaft/axle stiffnesses, meshes (spec sections 1-2).

Body order (index, name): 0 flywheel, 1 clutch hub, 2 input shaft, 3 unloaded gear,
4 output shaft, 5 vehicle. Angles of the output-side bodies (unloaded gear, output shaft,
vehicle) are counted positive in the sense that makes each mesh deflection a sum
(``d3 = R_ie th_i + R_oe th_o``); in forward driving they therefore turn in the negative sense.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hbtool.model import validate as v
from hbtool.model.backlash import GearMesh

BODY_NAMES = ("flywheel", "clutch_hub", "input_shaft", "unloaded_gear", "output_shaft", "vehicle")
ELEMENT_NAMES = ("clutch", "input_shaft", "engaged_mesh", "unloaded_mesh", "axle")
ELEMENT_UNITS = ("rad", "rad", "m", "m", "rad")


@dataclass(frozen=True)
class Inertias:
    """Torsional inertias [kg m^2], each > 0 (spec section 1).

    Examples
    --------
    >>> from hbtool.model.driveline import Inertias
    >>> Inertias(flywheel=0.2).as_tuple()
    (0.2, 0.00576, 0.00453, 0.000523, 0.0078, 3.28)
    """

    flywheel: float = 1.38e-1
    clutch_hub: float = 5.76e-3
    input_shaft: float = 4.53e-3
    unloaded_gear: float = 5.23e-4
    output_shaft: float = 7.80e-3
    vehicle: float = 3.28

    def __post_init__(self) -> None:
        for name in BODY_NAMES:
            object.__setattr__(self, name, v.positive(f"driveline.inertia.{name}", getattr(self, name)))

    def as_tuple(self) -> tuple[float, ...]:
        """Inertias in body order."""
        return tuple(getattr(self, n) for n in BODY_NAMES)


@dataclass(frozen=True)
class GearRadii:
    """Base-circle radii [m], each > 0: engaged pair (input, output), unloaded pair (input, gear).

    Examples
    --------
    >>> from hbtool.model.driveline import GearRadii
    >>> GearRadii().engaged_output
    0.046
    """

    engaged_input: float = 35.5e-3
    engaged_output: float = 46.0e-3
    unloaded_input: float = 45.9e-3
    unloaded_gear: float = 35.6e-3

    def __post_init__(self) -> None:
        for name in ("engaged_input", "engaged_output", "unloaded_input", "unloaded_gear"):
            object.__setattr__(self, name, v.positive(f"driveline.radius.{name}", getattr(self, name)))


@dataclass(frozen=True)
class Driveline:
    """The driveline bodies and linear elements.

    Parameters
    ----------
    inertia : Inertias
    radius : GearRadii
    clutch_stiffness : float
        Linear clutch stiffness k_C [N m/rad] of the LTI model (section 2) and of the
        modal damping matrix.
    input_shaft_stiffness : float
        k_i [N m/rad].
    axle_stiffness : float
        k_VE2 [N m/rad].
    mesh : GearMesh
        Mesh stiffness k_g [N/m] and backlash b [m], shared by both pairs.

    Examples
    --------
    >>> from hbtool.model.driveline import Driveline
    >>> d = Driveline()
    >>> d.clutch_stiffness
    1838.0
    >>> round(d.engaged_ratio, 4), round(d.unloaded_ratio, 4)
    (0.7717, 1.2893)
    """

    inertia: Inertias = field(default_factory=Inertias)
    radius: GearRadii = field(default_factory=GearRadii)
    clutch_stiffness: float = 1838.0
    input_shaft_stiffness: float = 1.0e4
    axle_stiffness: float = 6.63e2
    mesh: GearMesh = field(default_factory=GearMesh)

    def __post_init__(self) -> None:
        object.__setattr__(self, "clutch_stiffness", v.positive("driveline.stiffness.clutch", self.clutch_stiffness))
        object.__setattr__(
            self,
            "input_shaft_stiffness",
            v.positive("driveline.stiffness.input_shaft", self.input_shaft_stiffness),
        )
        object.__setattr__(self, "axle_stiffness", v.positive("driveline.stiffness.axle", self.axle_stiffness))

    @property
    def engaged_ratio(self) -> float:
        """R_ie / R_oe: output-shaft speed per input-shaft speed (magnitude)."""
        return self.radius.engaged_input / self.radius.engaged_output

    @property
    def unloaded_ratio(self) -> float:
        """R_iu / R_ou: unloaded-gear speed per input-shaft speed (magnitude)."""
        return self.radius.unloaded_input / self.radius.unloaded_gear
