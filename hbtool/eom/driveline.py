"""Equations of motion of the driveline (spec sections 2 and 5).

Absolute coordinates theta = [th_f, th_h, th_i, th_u, th_o, th_VE2] (rad), body order of
:data:`hbtool.model.driveline.BODY_NAMES`. Element deformations d = P theta (eq. 7):

    d1 = th_f - th_h                (clutch, rad)
    d2 = th_h - th_i                (input shaft, rad)
    d3 = R_ie th_i + R_oe th_o      (engaged mesh, m; > b/2 is drive-flank contact)
    d4 = R_iu th_i + R_ou th_u      (unloaded mesh, m)
    d5 = th_o - th_VE2              (axle, rad)

The element forces f(d, ddot) act on the bodies as -P^T f, so
M theta'' = -P^T f + T(t) and, with G = P M^-1 P^T,

    G^-1 d'' + f(d, d') = G^-1 P M^-1 T(t),

which is closed in d: P annihilates the rigid-body mode (P r = 0), so the uniform rotation
and any net mean torque drop out exactly. The damping C = P^T C_d P (it annihilates r too)
contributes C_d d'. This relative system, with the clutch and both meshes as nonlinear
elements and the input shaft and axle as linear springs, is a
:class:`~hbtool.eom.system.MechanicalSystem` in d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hbtool.eom.damping import modal_damping_matrix
from hbtool.eom.elements import Backlash, ClutchElement
from hbtool.eom.system import HarmonicExcitation, MechanicalSystem
from hbtool.exceptions import ModelError
from hbtool.model.driveline import ELEMENT_NAMES, ELEMENT_UNITS, Driveline
from hbtool.model.vehicle import Damping, DrivelineCase

CLUTCH, SHAFT, ENGAGED, UNLOADED, AXLE = range(5)


def deformation_matrix(driveline: Driveline) -> NDArray[np.float64]:
    """P (5 x 6) with d = P theta.

    Examples
    --------
    >>> from hbtool.eom.driveline import deformation_matrix
    >>> from hbtool.model.driveline import Driveline
    >>> p = deformation_matrix(Driveline())
    >>> p.shape, p[0].tolist()
    ((5, 6), [1.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    """
    r = driveline.radius
    return np.array(
        [
            [1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, -1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, r.engaged_input, 0.0, r.engaged_output, 0.0],
            [0.0, 0.0, r.unloaded_input, r.unloaded_gear, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0, -1.0],
        ]
    )


def rigid_body_mode(driveline: Driveline) -> NDArray[np.float64]:
    """The null vector r of P (P r = 0), scaled so that the flywheel entry is 1.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.driveline import deformation_matrix, rigid_body_mode
    >>> from hbtool.model.driveline import Driveline
    >>> r = rigid_body_mode(Driveline())
    >>> np.round(r, 4).tolist()
    [1.0, 1.0, 1.0, -1.2893, -0.7717, -0.7717]
    >>> bool(np.allclose(deformation_matrix(Driveline()) @ r, 0.0))
    True
    """
    return np.array([1.0, 1.0, 1.0, -driveline.unloaded_ratio, -driveline.engaged_ratio, -driveline.engaged_ratio])


def mass_matrix(driveline: Driveline) -> NDArray[np.float64]:
    """M = diag(inertias) [kg m^2].

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.driveline import mass_matrix
    >>> from hbtool.model.driveline import Driveline
    >>> np.diag(mass_matrix(Driveline())).tolist()
    [0.138, 0.00576, 0.00453, 0.000523, 0.0078, 3.28]
    """
    return np.diag(driveline.inertia.as_tuple())


def element_stiffnesses(driveline: Driveline, clutch_stiffness: float | None = None) -> NDArray[np.float64]:
    """Linear element stiffnesses (k_C, k_i, k_g, k_g, k_VE2), meshes in contact.

    Examples
    --------
    >>> from hbtool.eom.driveline import element_stiffnesses
    >>> from hbtool.model.driveline import Driveline
    >>> element_stiffnesses(Driveline()).tolist()
    [1838.0, 10000.0, 270000000.0, 270000000.0, 663.0]
    >>> float(element_stiffnesses(Driveline(), clutch_stiffness=10.1)[0])
    10.1
    """
    kc = driveline.clutch_stiffness if clutch_stiffness is None else clutch_stiffness
    kg = driveline.mesh.stiffness
    return np.array([kc, driveline.input_shaft_stiffness, kg, kg, driveline.axle_stiffness])


def stiffness_matrix(driveline: Driveline, clutch_stiffness: float | None = None) -> NDArray[np.float64]:
    """K = P^T diag(k) P of the LTI model (eq. 4).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.driveline import rigid_body_mode, stiffness_matrix
    >>> from hbtool.model.driveline import Driveline
    >>> k = stiffness_matrix(Driveline())
    >>> k.shape, bool(np.allclose(k, k.T)), bool(np.allclose(k @ rigid_body_mode(Driveline()), 0.0))
    ((6, 6), True, True)
    """
    p = deformation_matrix(driveline)
    return p.T @ np.diag(element_stiffnesses(driveline, clutch_stiffness)) @ p


def relative_mass_matrix(driveline: Driveline) -> NDArray[np.float64]:
    """G^-1 = (P M^-1 P^T)^-1, the mass matrix of the relative coordinates d.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.driveline import relative_mass_matrix
    >>> from hbtool.model.driveline import Driveline
    >>> g_inv = relative_mass_matrix(Driveline())
    >>> g_inv.shape, bool(np.all(np.linalg.eigvalsh(g_inv) > 0))
    ((5, 5), True)
    """
    p = deformation_matrix(driveline)
    g = p @ np.diag(1.0 / np.asarray(driveline.inertia.as_tuple())) @ p.T
    mr = np.linalg.inv(g)
    return 0.5 * (mr + mr.T)


def relative_damping_matrix(driveline: Driveline, damping: Damping) -> NDArray[np.float64]:
    """C_d (5 x 5) with C = P^T C_d P.

    ``modal``: ``damping.ratio`` on every mode of the relative LTI system, which are the
    flexible modes of the absolute model (linear clutch stiffness, meshes in contact);
    built in d, it has no component on the rigid-body mode at all.
    ``element``: diag(c).

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.driveline import relative_damping_matrix
    >>> from hbtool.model.driveline import Driveline
    >>> from hbtool.model.vehicle import Damping
    >>> c = relative_damping_matrix(Driveline(), Damping(model="element", element=(1.0, 2.0, 3.0, 4.0, 5.0)))
    >>> np.diag(c).tolist()
    [1.0, 2.0, 3.0, 4.0, 5.0]
    >>> relative_damping_matrix(Driveline(), Damping(ratio=0.05)).shape
    (5, 5)
    """
    if damping.model == "modal":
        # the relative coordinates have no rigid-body mode (structure, not a frequency threshold)
        return modal_damping_matrix(
            relative_mass_matrix(driveline), np.diag(element_stiffnesses(driveline)), damping.ratio, rigid_modes=0
        )
    return np.diag(np.asarray(damping.element, dtype=float))


def damping_matrix(driveline: Driveline, damping: Damping) -> NDArray[np.float64]:
    """Absolute damping matrix C = P^T C_d P (6 x 6); C r = 0 for the rigid-body mode r.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.eom.driveline import damping_matrix, rigid_body_mode
    >>> from hbtool.model.driveline import Driveline
    >>> from hbtool.model.vehicle import Damping
    >>> c = damping_matrix(Driveline(), Damping())
    >>> c.shape, bool(np.allclose(c @ rigid_body_mode(Driveline()), 0.0))
    ((6, 6), True)
    """
    p = deformation_matrix(driveline)
    return p.T @ relative_damping_matrix(driveline, damping) @ p


@dataclass(frozen=True, eq=False)
class DrivelineModel:
    """The driveline equations of motion for one case.

    Attributes
    ----------
    case : DrivelineCase
    system : MechanicalSystem
        The closed relative-coordinate system in d (5 DOFs).
    deformation : ndarray, shape (5, 6)
        P.
    mass_abs, stiffness_abs, damping_abs : ndarray, shape (6, 6)
        Absolute LTI matrices (stiffness with the linear clutch, meshes in contact).
    load : ndarray, shape (5, 6)
        L = G^-1 P M^-1, mapping body torques to generalised forces in d.

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import driveline_model
    >>> model = driveline_model(load_vehicle().case("A", "wot", 1800))
    >>> round(model.firing_omega, 3), model.deformation.shape, model.mass_abs.shape
    (376.991, (5, 6), (6, 6))
    """

    case: DrivelineCase
    system: MechanicalSystem
    deformation: NDArray[np.float64]
    mass_abs: NDArray[np.float64]
    stiffness_abs: NDArray[np.float64]
    damping_abs: NDArray[np.float64]
    load: NDArray[np.float64]

    @property
    def firing_omega(self) -> float:
        """Excitation (firing) angular frequency [rad/s] of the case."""
        return self.case.operating.firing_omega


def body_torques(case: DrivelineCase) -> tuple[NDArray, NDArray, NDArray]:
    """Mean, cosine and sine body-torque coefficients (6,), (H, 6), (H, 6): engine + drags.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import body_torques
    >>> case = load_vehicle().case("A", "wot", 1800)
    >>> mean, cos, sin = body_torques(case)
    >>> np.round(mean, 2).tolist()
    [168.9, 0.0, -26.12, 1.35, 20.16, 162.6]
    >>> cos.shape, round(float(cos[0, 0]), 2), float(cos[0, 1])
    ((5, 6), -88.41, 0.0)
    """
    mean = case.drags.body_torques()
    mean[0] += case.torque.mean
    a, b = case.torque.cos_sin()
    cos = np.zeros((a.size, 6))
    sin = np.zeros((a.size, 6))
    cos[:, 0] = a
    sin[:, 0] = b
    return mean, cos, sin


def static_element_torques(case: DrivelineCase) -> NDArray[np.float64]:
    """Mean torques [N m] carried by the five elements (clutch, shaft, meshes, axle).

    The body torques less the inertia torques of the net rigid-body acceleration (zero when
    the drags balance the engine) are carried by the elements: P^T tau = mean - M r a.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.config import load_vehicle
    >>> from hbtool.eom.driveline import static_element_torques
    >>> np.round(static_element_torques(load_vehicle().case("A", "wot", 1800)), 2).tolist()[:2]
    [168.9, 168.9]
    """
    mean, _, _ = body_torques(case)
    p, m, r = deformation_matrix(case.driveline), mass_matrix(case.driveline), rigid_body_mode(case.driveline)
    net = mean - m @ r * ((r @ mean) / (r @ m @ r))
    return np.linalg.lstsq(p.T, net, rcond=None)[0]


def check_static_balance(case: DrivelineCase) -> None:
    """A ModelError when the clutch cannot carry the case's mean clutch torque: its elastic
    curve levels off below it (zero stiffness in the last stages of that side, no stopper), so
    no static equilibrium exists and no solver can find a steady state."""
    torque = float(static_element_torques(case)[CLUTCH])
    lo, hi = case.clutch.static_torque_range()
    if lo < torque < hi:
        return
    name, side = case.clutch.name, "positive" if torque > 0 else "negative"
    reach = hi if torque > 0 else lo
    raise ModelError(
        f"clutch {name} cannot carry the mean clutch torque {torque:.1f} N m of the "
        f"{case.operating.condition} condition: its elastic torque levels off at {reach:.1f} N m on the "
        f"{side} side (clutch.{name}.stiffness = {list(case.clutch.stiffness)}, "
        f"stopper_{side} = {str(getattr(case.clutch, 'stopper_' + side)).lower()}), so there is no static "
        "equilibrium; give the last stages on that side a stiffness or enable the stopper"
    )


def _forcing(case: DrivelineCase, load: NDArray) -> HarmonicExcitation:
    """The generalised forcing of a case: engine torque and drags mapped onto the coordinates."""
    mean, cos, sin = body_torques(case)
    return HarmonicExcitation(load @ mean, cos @ load.T, sin @ load.T)


class _MapForcing:
    """``omega -> HarmonicExcitation`` of a case with an engine torque map: the map's harmonics
    (and at WOT the drags rebalanced against its mean) at the engine speed of each firing
    frequency. A class, not a closure, so that a system carrying it pickles (process pools)."""

    def __init__(self, case: DrivelineCase, load: NDArray) -> None:
        self.case, self.load = case, load
        self.per_rpm = case.operating.firing_omega / case.operating.rpm
        self._memo: dict[float, HarmonicExcitation] = {}

    def __call__(self, omega: float) -> HarmonicExcitation:
        key = float(omega)
        if key not in self._memo:
            if len(self._memo) > 16:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = _forcing(self.case.at_rpm(key / self.per_rpm), self.load)
        return self._memo[key]

    def rate(self, omega: float) -> tuple[NDArray, NDArray, NDArray]:
        """d(mean, cos, sin)/d omega: central inside the map, one-sided at its end speeds (beyond
        them the map holds its end values, and a difference across the end would halve the slope)."""
        rpm, table = float(omega) / self.per_rpm, self.case.torque_map.rpm
        h = 1e-6 * max(abs(rpm), 1e-12)
        up, dn = min(rpm + h, table[-1]), max(rpm - h, table[0])
        a, b = self(up * self.per_rpm), self(dn * self.per_rpm)
        step = (up - dn) * self.per_rpm
        return tuple((getattr(a, k) - getattr(b, k)) / step for k in ("mean", "cos", "sin"))

    def __getstate__(self) -> dict:
        return {"case": self.case, "load": self.load, "per_rpm": self.per_rpm, "_memo": {}}


def driveline_model(case: DrivelineCase) -> DrivelineModel:
    """Build the equations of motion of a case.

    Parameters
    ----------
    case : DrivelineCase

    Returns
    -------
    DrivelineModel

    Examples
    --------
    >>> from hbtool.config import load_vehicle
    >>> model = driveline_model(load_vehicle().case("B", "wot"))
    >>> model.system.n_dof, [e.name for e in model.system.elements]
    (5, ['clutch', 'engaged_mesh', 'unloaded_mesh'])
    """
    check_static_balance(case)
    dl = case.driveline
    p = deformation_matrix(dl)
    m = mass_matrix(dl)
    mr = relative_mass_matrix(dl)
    cd = relative_damping_matrix(dl, case.damping)
    load = mr @ p @ np.diag(1.0 / np.diag(m))
    kr = np.zeros((5, 5))
    kr[SHAFT, SHAFT] = dl.input_shaft_stiffness
    kr[AXLE, AXLE] = dl.axle_stiffness
    unit = np.eye(5)
    mesh = dl.mesh
    elements = (
        ClutchElement(unit[CLUTCH], case.clutch, name="clutch"),
        Backlash(unit[ENGAGED], mesh.stiffness, 0.5 * mesh.backlash, mesh.law, mesh.sharpness, name="engaged_mesh"),
        Backlash(unit[UNLOADED], mesh.stiffness, 0.5 * mesh.backlash, mesh.law, mesh.sharpness, name="unloaded_mesh"),
    )

    excitation = _forcing(case, load)
    schedule = _MapForcing(case, load) if case.torque_map is not None else None
    half_gap = max(0.5 * mesh.backlash, 1e-6)
    system = MechanicalSystem(
        mass=mr,
        damping=cd,
        stiffness=kr,
        elements=elements,
        excitation=excitation,
        dof_names=ELEMENT_NAMES,
        dof_units=ELEMENT_UNITS,
        dof_scale=np.array([0.1, 0.01, half_gap, half_gap, 0.1]),
        excitation_schedule=schedule,
    )
    return DrivelineModel(case, system, p, m, stiffness_matrix(dl), p.T @ cd @ p, load)
