"""Drag torques (spec section 7, eqs. 26-31).

All four drags are magnitudes [N m] that resist the rotation of their body. With the sign
convention of :mod:`hbtool.model.driveline` (output-side bodies turn in the negative
sense) they enter the body equations of (input shaft, unloaded gear, output shaft,
vehicle) as (-T_Di, +T_Du, +T_Do, +T_DVE2). T_Du is applied to the unloaded gear alone
(as in the paper's 5DOF reduction); its reaction on the output shaft is neglected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hbtool.exceptions import ModelError
from hbtool.model import validate as v
from hbtool.model.driveline import Driveline

COAST_DRAG_MODES = ("unloaded_only", "literal")


@dataclass(frozen=True)
class VehicleLoad:
    """Tyre-friction vehicle drag and the final drive (eq. 26).

    Parameters
    ----------
    friction_coefficient : float
        mu_s1, dynamic tyre friction (0.35).
    vehicle_mass : float
        [kg] (1500).
    front_axle_share : float
        Fraction of the weight on the driven front axle (0.7).
    gravity : float
        [m/s^2] (9.81).
    tyre_radius : float
        R_T [m] (0.2159).
    final_drive_ratio : float
        R_d / R_od (> 0). Not given by the paper; the default 4.79 (R_od/R_d = 0.2089) is
        inferred from the paper's results (spec section 7); c > 0 needs it above ~3.556.
    unloaded_drag_share : float
        The paper's 0.1 factor of the unloaded-gear drag in eqs. 29-31, in [0, 1].

    Examples
    --------
    >>> from hbtool.model.drag import VehicleLoad
    >>> load = VehicleLoad()
    >>> round(load.tyre_drag, 2)
    778.36
    """

    friction_coefficient: float = 0.35
    vehicle_mass: float = 1500.0
    front_axle_share: float = 0.7
    gravity: float = 9.81
    tyre_radius: float = 0.2159
    final_drive_ratio: float = 1.0 / 0.2089
    unloaded_drag_share: float = 0.1

    def __post_init__(self) -> None:
        for name in (
            "friction_coefficient",
            "vehicle_mass",
            "front_axle_share",
            "gravity",
            "tyre_radius",
            "final_drive_ratio",
        ):
            object.__setattr__(self, name, v.positive(f"drag.{name}", getattr(self, name)))
        object.__setattr__(
            self, "unloaded_drag_share", v.nonnegative("drag.unloaded_drag_share", self.unloaded_drag_share)
        )
        if self.front_axle_share > 1.0:
            raise ModelError(
                f"drag.front_axle_share is the share of the vehicle weight on the front axle, in (0, 1], "
                f"got {self.front_axle_share!r}"
            )
        if self.unloaded_drag_share > 1.0:
            raise ModelError(
                f"drag.unloaded_drag_share is the share of the drag taken by the unloaded gear, in [0, 1], "
                f"got {self.unloaded_drag_share!r}"
            )

    @property
    def tyre_drag(self) -> float:
        """T_Dve = mu W_front R_T at the tyre [N m]."""
        return self.friction_coefficient * self.front_axle_share * self.vehicle_mass * self.gravity * self.tyre_radius


@dataclass(frozen=True)
class DragTorques:
    """Constant drag torque magnitudes [N m] on the four driven bodies.

    Parameters
    ----------
    input_shaft, unloaded_gear, output_shaft, vehicle : float
        T_Di, T_Du, T_Do, T_DVE2 [N m], each >= 0.

    Examples
    --------
    >>> from hbtool.model.drag import DragTorques
    >>> drags = DragTorques(input_shaft=1.0, unloaded_gear=2.0, output_shaft=3.0, vehicle=4.0)
    >>> drags.body_torques().tolist()
    [0.0, 0.0, -1.0, 2.0, 3.0, 4.0]
    """

    input_shaft: float
    unloaded_gear: float
    output_shaft: float
    vehicle: float

    def __post_init__(self) -> None:
        for name in ("input_shaft", "unloaded_gear", "output_shaft", "vehicle"):
            object.__setattr__(self, name, v.nonnegative(f"drag.{name}", getattr(self, name)))

    def body_torques(self) -> np.ndarray:
        """External drag torques on the six bodies, with the signs of the module docstring."""
        return np.array([0.0, 0.0, -self.input_shaft, self.unloaded_gear, self.output_shaft, self.vehicle])


def wot_drag_torques(
    mean_torque: float, shaft_speed: float, driveline: Driveline, load: VehicleLoad
) -> tuple[DragTorques, float]:
    """Drag torques in steady WOT driving: the input-referred total equals T_M (eqs. 27-31).

    Parameters
    ----------
    mean_torque : float
        Mean engine torque T_M [N m].
    shaft_speed : float
        Input-shaft speed w_i [rad/s].
    driveline : Driveline
    load : VehicleLoad

    Returns
    -------
    drags : DragTorques
    viscous_coefficient : float
        The speed-proportional drag coefficient c [N m s/rad].

    Raises
    ------
    ModelError
        If the final drive leaves no torque for the gearbox drags (c <= 0).

    Examples
    --------
    >>> import math
    >>> from hbtool.model.drag import VehicleLoad, wot_drag_torques
    >>> from hbtool.model.driveline import Driveline
    >>> drags, c = wot_drag_torques(168.9, 2 * math.pi * 1800 / 60, Driveline(), VehicleLoad())
    >>> round(drags.input_shaft, 2), round(drags.vehicle, 2), round(c, 4)
    (26.12, 162.6, 0.1386)
    """
    re = driveline.engaged_ratio
    ru = driveline.unloaded_ratio
    share = load.unloaded_drag_share
    t_ve2 = load.tyre_drag / load.final_drive_ratio
    t_vee = re * t_ve2
    c = (mean_torque - t_vee) / ((1.0 + re**2 + share * (ru**2 - ru * re)) * shaft_speed)
    if c <= 0:
        raise ModelError(
            f"the vehicle drag ({t_vee:.1f} N m at the input shaft: drag.friction_coefficient, "
            "drag.vehicle_mass, drag.front_axle_share, drag.tyre_radius over drag.final_drive_ratio = "
            f"{load.final_drive_ratio!r}) exceeds the mean engine torque {mean_torque!r} N m, so no "
            "steady drag balance exists; lower the drag or raise the final-drive ratio"
        )
    drags = DragTorques(
        input_shaft=c * shaft_speed,
        unloaded_gear=share * c * (ru - re) * shaft_speed,
        output_shaft=c * re * shaft_speed,
        vehicle=t_ve2,
    )
    return drags, float(c)
