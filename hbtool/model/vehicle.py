"""The vehicle: driveline + clutch variants + operating conditions, and one analysis case.

A :class:`Vehicle` is what a configuration file describes (the built-in default is the
paper's vehicle). :meth:`Vehicle.case` picks one clutch, one condition and an engine
speed and returns a :class:`DrivelineCase`, the complete physical input of every solver.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

from hbtool.exceptions import ModelError
from hbtool.model import validate as v
from hbtool.model.clutch import ClutchDamper
from hbtool.model.drag import COAST_DRAG_MODES, DragTorques, VehicleLoad, wot_drag_torques
from hbtool.model.driveline import ELEMENT_NAMES, Driveline
from hbtool.model.engine import CONDITIONS, EngineTorque, EngineTorqueMap, OperatingCondition, coast_effective_torque

DAMPING_MODELS = ("modal", "element")


@dataclass(frozen=True)
class Damping:
    """Viscous damping of the driveline.

    Parameters
    ----------
    model : {"modal", "element"}
        ``"modal"``: ``ratio`` on every flexible mode of the linear model (meshes in contact,
        linear clutch stiffness), none on the rigid-body mode; ``"element"``: one viscous
        coefficient per element.
    ratio : float
        Modal damping ratio (0.05).
    element : tuple of 5 float
        Element coefficients (clutch, input shaft, engaged mesh, unloaded mesh, axle)
        [N m s/rad, N m s/rad, N s/m, N s/m, N m s/rad], used by ``model="element"``.

    Examples
    --------
    >>> from hbtool.model.vehicle import Damping
    >>> d = Damping()
    >>> d.model, d.ratio
    ('modal', 0.05)
    >>> Damping(model="rayleigh")
    Traceback (most recent call last):
    ...
    hbtool.exceptions.ModelError: damping.model must be one of 'modal', 'element'; got 'rayleigh'
    """

    model: str = "modal"
    ratio: float = 0.05
    element: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        v.choice("damping.model", self.model, DAMPING_MODELS)
        ratio = v.nonnegative("damping.ratio", self.ratio)
        if ratio >= 1.0:
            # an overdamped mode has no natural frequency and no ratio a modal table could report
            raise ModelError(f"damping.ratio must be in [0, 1) (a modal damping ratio), got {self.ratio!r}")
        object.__setattr__(self, "ratio", ratio)
        el = v.float_tuple("damping.element", self.element)
        if len(el) != len(ELEMENT_NAMES):
            raise ModelError(f"damping.element needs {len(ELEMENT_NAMES)} coefficients, got {len(el)}")
        for name, c in zip(ELEMENT_NAMES, el):
            v.nonnegative(f"damping.element.{name}", c)
        object.__setattr__(self, "element", el)


@dataclass(frozen=True)
class ConditionSpec:
    """One engine condition at its reference speed: torque, drags and stopper use.

    Parameters
    ----------
    name : {"wot", "coast"}
    rpm : float
        Reference engine speed [r/min] at which the torque harmonics are given.
    torque : EngineTorque
        Torque applied at the flywheel (for coast: the effective tip-out torque).
    drags : DragTorques
    stoppers : bool
        Whether the clutches' enabled stoppers are used under this condition.
    torque_map : EngineTorqueMap or None
        Torque harmonics vs engine speed; None holds ``torque`` constant over speed.

    Examples
    --------
    >>> from hbtool.model.drag import DragTorques
    >>> from hbtool.model.engine import EngineTorque
    >>> from hbtool.model.vehicle import ConditionSpec
    >>> spec = ConditionSpec("wot", 1800, EngineTorque(168.9, (251.5,), (-1.93,)),
    ...                      DragTorques(26.1, 1.35, 20.2, 162.6), stoppers=False)
    >>> spec.rpm, spec.torque_map
    (1800.0, None)
    """

    name: str
    rpm: float
    torque: EngineTorque
    drags: DragTorques
    stoppers: bool
    torque_map: EngineTorqueMap | None = None

    def __post_init__(self) -> None:
        v.choice("condition", self.name, CONDITIONS)
        object.__setattr__(self, "rpm", v.positive(f"condition.{self.name}.rpm", self.rpm))


@dataclass(frozen=True)
class DrivelineCase:
    """Everything a solver needs for one clutch, one condition and one engine speed.

    Parameters
    ----------
    driveline : Driveline
    clutch : ClutchDamper
        With the stoppers that this condition uses.
    torque : EngineTorque
        Flywheel torque (held at the condition's reference values over engine speed).
    drags : DragTorques
    operating : OperatingCondition
        Condition name and engine speed [r/min].
    damping : Damping
    torque_map : EngineTorqueMap or None
        When set, :meth:`at_rpm` takes the torque from this map.
    drag_load : VehicleLoad or None
        When set (WOT with a torque map), :meth:`at_rpm` rebalances the drags against the
        mapped mean torque (spec section 7).

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> case = load_vehicle().case("A", "wot", 1800)
    >>> case.label
    'A-wot-1800'
    >>> faster = case.at_rpm(2400)
    >>> faster.label, faster.operating.firing_frequency
    ('A-wot-2400', 80.0)
    """

    driveline: Driveline
    clutch: ClutchDamper
    torque: EngineTorque
    drags: DragTorques
    operating: OperatingCondition
    damping: Damping
    torque_map: EngineTorqueMap | None = None
    drag_load: VehicleLoad | None = None

    @property
    def label(self) -> str:
        """Short label, e.g. ``"A-wot-1800"``."""
        return f"{self.clutch.name}-{self.operating.condition}-{self.operating.rpm:g}"

    def at_rpm(self, rpm: float) -> DrivelineCase:
        """The same case at another engine speed [r/min].

        Without a torque map the torque and drags are held (the default source of spec
        section 6); with one, the torque is interpolated at ``rpm`` and, at WOT, the drags
        are rebalanced against its mean.
        """
        op = replace(self.operating, rpm=rpm)
        if self.torque_map is None:
            return replace(self, operating=op)
        torque = self.torque_map(op.rpm)
        drags = self.drags
        if self.drag_load is not None:
            drags, _ = wot_drag_torques(torque.mean, op.shaft_speed, self.driveline, self.drag_load)
        return replace(self, operating=op, torque=torque, drags=drags)


@dataclass(frozen=True)
class Vehicle:
    """A driveline with its clutch variants and operating conditions.

    Parameters
    ----------
    driveline : Driveline
    damping : Damping
    load : VehicleLoad
    clutches : mapping of str to ClutchDamper
    conditions : mapping of str to ConditionSpec
    cylinders, strokes : int
    config : mapping
        The configuration (TOML) dictionary this vehicle was built from (provenance).

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> vehicle = load_vehicle()
    >>> sorted(vehicle.clutches), sorted(vehicle.conditions), vehicle.cylinders
    (['A', 'B', 'C'], ['coast', 'wot'], 4)
    """

    driveline: Driveline
    damping: Damping
    load: VehicleLoad
    clutches: Mapping[str, ClutchDamper]
    conditions: Mapping[str, ConditionSpec]
    cylinders: int = 4
    strokes: int = 4
    config: Mapping = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "clutches", MappingProxyType(dict(self.clutches)))
        object.__setattr__(self, "conditions", MappingProxyType(dict(self.conditions)))

    def case(self, clutch: str, condition: str, rpm: float | None = None) -> DrivelineCase:
        """One analysis case.

        Parameters
        ----------
        clutch : str
            A clutch name of this vehicle (``"A"``, ``"B"``, ``"C"`` in the default).
        condition : {"wot", "coast"}
        rpm : float, optional
            Engine speed [r/min]; default: the condition's reference speed.

        Returns
        -------
        DrivelineCase

        Examples
        --------
        >>> from hbtool.config import load_vehicle
        >>> case = load_vehicle().case("A", "wot", 1800)
        >>> case.operating.firing_frequency
        60.0
        """
        if clutch not in self.clutches:
            raise ModelError(f"unknown clutch {clutch!r}; this vehicle has {', '.join(self.clutches)}")
        if condition not in self.conditions:
            raise ModelError(f"unknown condition {condition!r}; use one of {', '.join(self.conditions)}")
        spec = self.conditions[condition]
        c = self.clutches[clutch]
        if not spec.stoppers:
            c = replace(c, stopper_positive=False, stopper_negative=False)
        op = OperatingCondition(condition, spec.rpm if rpm is None else rpm, self.cylinders, self.strokes)
        case = DrivelineCase(
            self.driveline,
            c,
            spec.torque,
            spec.drags,
            op,
            self.damping,
            spec.torque_map,
            self.load if (spec.torque_map is not None and condition == "wot") else None,
        )
        return case.at_rpm(op.rpm) if spec.torque_map is not None else case


def build_conditions(
    driveline: Driveline,
    load: VehicleLoad,
    wot: tuple[float, EngineTorque, bool],
    coast: tuple[float, EngineTorque, float, EngineTorque, bool, str],
    maps: dict[str, EngineTorqueMap | None] | None = None,
) -> dict[str, ConditionSpec]:
    """WOT and coast condition specs from the engine data (spec sections 6-7).

    Parameters
    ----------
    wot : (rpm, torque, stoppers)
    coast : (idle_rpm, idle_torque, drive_rpm, drive_torque, stoppers, drag_mode)
        ``drag_mode`` ``"unloaded_only"`` (default: T_Ec plus the unloaded-gear drag at the
        pre-tip-out WOT state) or ``"literal"`` (T_Ec plus all four drags).
    maps : dict, optional
        Condition name -> torque map over engine speed (for coast: of the effective torque).

    Examples
    --------
    >>> from hbtool.model.drag import VehicleLoad
    >>> from hbtool.model.driveline import Driveline
    >>> from hbtool.model.engine import EngineTorque
    >>> from hbtool.model.vehicle import build_conditions
    >>> wot = (1800.0, EngineTorque(168.9, (251.5,), (-1.93,)), False)
    >>> idle = EngineTorque(20.0, (10.0,), (0.0,))
    >>> drive = EngineTorque(150.0, (30.0,), (0.0,))
    >>> coast = (700.0, idle, 3000.0, drive, True, "unloaded_only")
    >>> specs = build_conditions(Driveline(), VehicleLoad(), wot, coast)
    >>> sorted(specs), specs["coast"].rpm, specs["coast"].torque.mean
    (['coast', 'wot'], 3000.0, -130.0)
    >>> round(specs["coast"].drags.unloaded_gear, 4), specs["coast"].drags.input_shaft
    (0.7633, 0.0)
    """
    maps = maps or {}
    import math

    rpm_w, tq_w, stop_w = wot
    v.positive("condition.wot.rpm", rpm_w)
    drags_w, _ = wot_drag_torques(tq_w.mean, 2 * math.pi * rpm_w / 60, driveline, load)
    idle_rpm, idle, drive_rpm, drive, stop_c, mode = coast
    v.positive("condition.coast.idle.rpm", idle_rpm)
    v.choice("condition.coast.drag", mode, COAST_DRAG_MODES)
    drags_pre, _ = wot_drag_torques(
        drive.mean, 2 * math.pi * v.positive("condition.coast.drive.rpm", drive_rpm) / 60, driveline, load
    )
    if mode == "unloaded_only":
        drags_c = DragTorques(0.0, drags_pre.unloaded_gear, 0.0, 0.0)
    else:
        drags_c = drags_pre
    return {
        "wot": ConditionSpec("wot", rpm_w, tq_w, drags_w, stop_w, maps.get("wot")),
        "coast": ConditionSpec(
            "coast", drive_rpm, coast_effective_torque(idle, drive), drags_c, stop_c, maps.get("coast")
        ),
    }
