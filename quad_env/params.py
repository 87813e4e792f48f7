"""Physical parameters of the quadrotor model (3)-(5), Table II of the paper.

The parameters live in a frozen dataclass, apart from any state (gymnax style).
Compiled kernels receive them as the named record :class:`PlantParams`, built by
:meth:`QuadrotorParams.record`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

from quad_env.checks import real_number


class PlantParams(NamedTuple):
    """:class:`QuadrotorParams` as the compiled kernels read it (built by
    :meth:`QuadrotorParams.record`). In the environments, where every drone flies its own
    plant, the same record holds one array (N,) per field."""

    mass: float
    arm_length: float
    inertia_x: float
    inertia_y: float
    inertia_z: float
    friction_x: float
    friction_y: float
    friction_z: float
    drag_x: float
    drag_y: float
    drag_z: float
    lift_coefficient: float
    reverse_moment: float
    rotor_inertia: float
    gravity: float
    pitch_divisor: float  #: inertia dividing the pitch row of Q: J_y (corrected) or J_x (as printed)


@dataclass(frozen=True)
class QuadrotorParams:
    """Parameters of the X-type quadrotor, eqs. (3)-(5) and Table II.

    Parameters
    ----------
    mass : float
        m [kg]. Table II: 0.12.
    arm_length : float
        l, rotor distance to the centre of mass [m]. Table II: 0.13.
    inertia_x, inertia_y, inertia_z : float
        J_x, J_y, J_z [kg m^2]. Table II prints J_x = 6.7e-5 but J_y = J_z = 7.5e-3;
        the printed values are kept (they are what the paper simulated).
    friction_x, friction_y, friction_z : float
        Aerodynamic friction coefficients K_fx, K_fy, K_fz [N m/(rad/s)].
    drag_x, drag_y, drag_z : float
        Translational drag coefficients K_dx, K_dy, K_dz [N/(m/s)].
    lift_coefficient : float
        K_l [N/(rad/s)^2] of the mixer (4).
    reverse_moment : float
        zeta [N m/(rad/s)^2] of the mixer (4).
    rotor_inertia : float
        J_r, rotational inertia of a rotor (gyroscopic term with Omega_bar).
    gravity : float
        g [m/s^2]. Not printed in the paper; 9.81.
    printed_pitch_row : bool
        The 5th row of Q(Gamma_2) in the paper divides ``(J_z - J_x) phi' psi'`` and
        ``J_r Omega_bar phi'`` by J_x, while (3) divides them by J_y. ``False`` (default)
        uses the corrected J_y of (3); ``True`` reproduces the printed Q.

    Notes
    -----
    The model is the paper's fully actuated "virtual input" form (5): u1 and u2 are
    virtual forces, not the underactuated physics of a real quadrotor.
    """

    mass: float = 0.12
    arm_length: float = 0.13
    inertia_x: float = 6.7e-5
    inertia_y: float = 7.5e-3
    inertia_z: float = 7.5e-3
    friction_x: float = 5.6e-4
    friction_y: float = 5.6e-4
    friction_z: float = 6.4e-4
    drag_x: float = 5.6e-4
    drag_y: float = 5.6e-4
    drag_z: float = 6.4e-4
    lift_coefficient: float = 3.0e-3
    reverse_moment: float = 3.2e-2
    rotor_inertia: float = 2.8e-5
    gravity: float = 9.81
    printed_pitch_row: bool = False

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            if field.name == "printed_pitch_row":
                continue
            positive = field.name in ("mass", "inertia_x", "inertia_y", "inertia_z", "arm_length",
                                      "lift_coefficient", "reverse_moment")
            real_number(f"quadrotor parameter {field.name}", getattr(self, field.name),
                        bound="positive" if positive else "nonnegative")

    def record(self) -> PlantParams:
        """The :class:`PlantParams` record read by the compiled kernels."""
        return PlantParams(
            float(self.mass), float(self.arm_length), float(self.inertia_x), float(self.inertia_y),
            float(self.inertia_z), float(self.friction_x), float(self.friction_y), float(self.friction_z),
            float(self.drag_x), float(self.drag_y), float(self.drag_z), float(self.lift_coefficient),
            float(self.reverse_moment), float(self.rotor_inertia), float(self.gravity),
            float(self.inertia_x if self.printed_pitch_row else self.inertia_y))

    def scaled(self, mass: float = 1.0, inertia: float = 1.0, drag: float = 1.0) -> QuadrotorParams:
        """A copy with mass, the three inertias, and all drag/friction coefficients scaled.

        Used for model mismatch: the plant's parameters differ from the controller's
        nominal ones.
        """
        return dataclasses.replace(
            self,
            mass=self.mass * mass,
            inertia_x=self.inertia_x * inertia,
            inertia_y=self.inertia_y * inertia,
            inertia_z=self.inertia_z * inertia,
            friction_x=self.friction_x * drag,
            friction_y=self.friction_y * drag,
            friction_z=self.friction_z * drag,
            drag_x=self.drag_x * drag,
            drag_y=self.drag_y * drag,
            drag_z=self.drag_z * drag,
        )


PAPER_PARAMS = QuadrotorParams()
