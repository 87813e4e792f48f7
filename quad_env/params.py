"""Physical parameters of the quadrotor model (3)-(5), Table II of the paper.

The parameters live in a frozen dataclass, apart from any state (gymnax style).
Compiled kernels receive them as a flat float64 vector, built by
:meth:`QuadrotorParams.as_array`; the ``P_*`` constants index that vector.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

# Index of each parameter in the flat vector handed to compiled kernels.
P_MASS = 0
P_ARM = 1
P_JX = 2
P_JY = 3
P_JZ = 4
P_KFX = 5
P_KFY = 6
P_KFZ = 7
P_KDX = 8
P_KDY = 9
P_KDZ = 10
P_KL = 11
P_ZETA = 12
P_JR = 13
P_GRAVITY = 14
P_PITCH_DIVISOR = 15  # inertia dividing the pitch row of Q: J_y (corrected) or J_x (as printed)
P_SIZE = 16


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
            value = getattr(self, field.name)
            if not np.isfinite(value):
                raise ValueError(f"quadrotor parameter {field.name} must be finite, got {value}")
            if field.name in ("mass", "inertia_x", "inertia_y", "inertia_z", "arm_length",
                              "lift_coefficient", "reverse_moment") and value <= 0:
                raise ValueError(f"quadrotor parameter {field.name} must be > 0, got {value}")
            if value < 0:
                raise ValueError(f"quadrotor parameter {field.name} must be >= 0, got {value}")

    def as_array(self) -> np.ndarray:
        """The flat float64 vector of the compiled kernels (indexed by the ``P_*`` constants)."""
        p = np.empty(P_SIZE)
        p[P_MASS] = self.mass
        p[P_ARM] = self.arm_length
        p[P_JX] = self.inertia_x
        p[P_JY] = self.inertia_y
        p[P_JZ] = self.inertia_z
        p[P_KFX] = self.friction_x
        p[P_KFY] = self.friction_y
        p[P_KFZ] = self.friction_z
        p[P_KDX] = self.drag_x
        p[P_KDY] = self.drag_y
        p[P_KDZ] = self.drag_z
        p[P_KL] = self.lift_coefficient
        p[P_ZETA] = self.reverse_moment
        p[P_JR] = self.rotor_inertia
        p[P_GRAVITY] = self.gravity
        p[P_PITCH_DIVISOR] = self.inertia_x if self.printed_pitch_row else self.inertia_y
        return p

    def scaled(self, mass: float = 1.0, inertia: float = 1.0, drag: float = 1.0) -> "QuadrotorParams":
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
