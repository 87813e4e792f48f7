"""Reference trajectories Γd(t) for position-and-attitude tracking.

Each reference gives the desired generalized position

    Γd(t) = [x_d, y_d, z_d, φ_d, θ_d, ψ_d] ∈ R^6

together with its analytic first and second time derivatives Γ̇d(t), Γ̈d(t),
which the controllers of the paper need through the tracking error of eq. (6),
ε(t) = Γ1(t) − Γd(t), its derivative ε̇ = Γ2 − Γ̇d, and the feed-forward term Γ̈d.
All derivatives are written out by hand with the chain rule; nothing here uses
finite differences or symbolic algebra at run time.

The two references of the paper are

* :class:`Butterfly` (Section V-B), and
* :class:`Lissajous` (Section V-C),

both with the constant attitude reference φ_d = θ_d = ψ_d = 0.1. Four extra
references (:class:`Hover`, :class:`Circle`, :class:`FigureEight`,
:class:`Helix`) are provided for experiments beyond the paper.

State layouts
-------------
The model (5) uses the GROUPED state [Γ1; Γ2] =
[x, y, z, φ, θ, ψ, ẋ, ẏ, ż, φ̇, θ̇, ψ̇]. The paper prints its initial states as
``[-0.4, 0, -0.5, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0]``; the zeros in every other
slot show that they are INTERLEAVED [x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇]
(see the project notes, "Experiments"). :meth:`Reference.paper_initial_state`
returns the interleaved vector as printed; :func:`initial_state_from_order`
converts it (or a grouped vector) to the grouped layout of the model, and
:func:`state_to_order` converts back.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from quad_env.checks import positive_number, real_number

__all__ = [
    "Reference",
    "Butterfly",
    "Lissajous",
    "Hover",
    "Circle",
    "FigureEight",
    "Helix",
    "REFERENCES",
    "PAPER_ATTITUDE",
    "PAPER_INITIAL_ATTITUDE",
    "EXTRA_POSITION_OFFSET",
    "STATE_ORDERS",
    "check_state_order",
    "initial_states_from_order",
    "make_reference",
    "reference_names",
    "initial_state_from_order",
    "state_to_order",
    "sample_reference_table",
]

#: Constant attitude reference (φ_d, θ_d, ψ_d) of Sections V-B and V-C.
PAPER_ATTITUDE: tuple[float, float, float] = (0.1, 0.1, 0.1)

#: Initial attitude (φ, θ, ψ) printed for both experiments of Sections V-B and V-C.
PAPER_INITIAL_ATTITUDE: tuple[float, float, float] = (-0.1, 0.3, 0.4)

#: Offset (Δx, Δy, Δz) of the default initial position from Γd(0) used by the extra
#: references (Hover, Circle, FigureEight, Helix). It is of the size of the paper's
#: offsets (the butterfly starts 0.4 m off in x, 0.14 m in y and 0.2 m below z_d).
EXTRA_POSITION_OFFSET: tuple[float, float, float] = (-0.4, 0.4, -0.2)

#: Accepted names of the 12-vector layouts.
STATE_ORDERS: tuple[str, str] = ("interleaved", "grouped")


# --------------------------------------------------------------------------- helpers


def _finite_tuple(name: str, value: object, n: int) -> tuple[float, ...]:
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"{name} needs {n} numbers, got {value!r}") from None
    if len(items) != n:
        raise ValueError(f"{name} needs {n} numbers, got {len(items)}")
    return tuple(real_number(f"{name}[{i}]", v) for i, v in enumerate(items))


def _set(obj: object, name: str, value: object) -> None:
    """Assign inside ``__post_init__`` of a frozen dataclass."""
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------- base


@dataclass(frozen=True)
class Reference:
    """Base class of the reference trajectories Γd(t) ∈ R^6.

    Parameters
    ----------
    attitude : tuple of 3 floats, keyword-only
        Constant attitude reference (φ_d, θ_d, ψ_d) in rad. Default
        ``(0.1, 0.1, 0.1)`` as in Sections V-B and V-C of the paper.

    Notes
    -----
    Subclasses implement :meth:`_translational`, which returns the desired
    position (x_d, y_d, z_d) and its first two derivatives. The attitude
    entries are constant, so their derivatives are zero. The controllers use
    the tracking error ε = Γ1 − Γd of eq. (6).
    """

    attitude: tuple[float, float, float] = field(default=PAPER_ATTITUDE, kw_only=True)

    name: ClassVar[str] = "reference"
    #: Former names of parameters, still taken (with a DeprecationWarning) but not listed.
    deprecated_keywords: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        _set(self, "attitude", _finite_tuple("attitude", self.attitude, 3))

    # -- to be provided by subclasses ------------------------------------------------
    def _translational(self, t: np.ndarray):
        """Return ``(pos, vel, acc)``, each a 3-tuple of arrays broadcastable to t."""
        raise NotImplementedError(f"{type(self).__name__} does not define a trajectory")

    def paper_initial_state(self) -> np.ndarray:
        """Default initial state, INTERLEAVED [x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇].

        Returns
        -------
        ndarray of shape (12,)
            Convert it with ``initial_state_from_order(x0, "interleaved")`` to the
            grouped layout of model (5).

        Notes
        -----
        The base implementation (used by the extra references) starts at rest at
        Γd(0) shifted by :data:`EXTRA_POSITION_OFFSET`, with the paper's initial
        attitude :data:`PAPER_INITIAL_ATTITUDE` = (−0.1, 0.3, 0.4).
        """
        pos, _, _ = self.evaluate(0.0)
        grouped = np.zeros(12)
        grouped[:3] = pos[:3] + np.asarray(EXTRA_POSITION_OFFSET)
        grouped[3:6] = PAPER_INITIAL_ATTITUDE
        return state_to_order(grouped, "interleaved")

    # -- public ---------------------------------------------------------------------
    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time in seconds; any shape.

        Returns
        -------
        gamma_d, gamma_d_dot, gamma_d_ddot : ndarray
            Γd(t), Γ̇d(t), Γ̈d(t) = [x, y, z, φ, θ, ψ] and derivatives, each of
            shape ``np.shape(t) + (6,)``, float64 (shape (6,) for a scalar ``t``).

        Notes
        -----
        The derivatives are analytic. They enter the tracking error of eq. (6),
        ε = Γ1 − Γd, its rate ε̇ = Γ2 − Γ̇d and the feed-forward term Γ̈d of the
        controllers.
        """
        t = np.asarray(t, dtype=np.float64)
        pos, vel, acc = self._translational(t)
        zero = np.zeros(t.shape)
        att = [np.full(t.shape, a) for a in self.attitude]

        def stack(xyz, angles):
            cols = [np.broadcast_to(np.asarray(c, dtype=np.float64), t.shape) for c in xyz]
            return np.stack(cols + list(angles), axis=-1)

        return (
            stack(pos, att),
            stack(vel, (zero, zero, zero)),
            stack(acc, (zero, zero, zero)),
        )

    def position(self, t) -> np.ndarray:
        """Γd(t) only; shape ``np.shape(t) + (6,)``."""
        return self.evaluate(t)[0]

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.evaluate(t)


# --------------------------------------------------------------------------- paper


@dataclass(frozen=True)
class Butterfly(Reference):
    """Butterfly-shaped reference of Section V-B.

    x_d = a sin(ωt) π1,  y_d = c_y + a cos(ωt) π1,  z_d = h,  with
    π1 = exp(cos(ωt)) − 2 cos(4ωt) − sin^5(ωt/12).

    Parameters
    ----------
    amplitude : float
        a; paper 0.5.
    period : float
        2π/ω in seconds; paper 10 (ω = π/5, so the slow term is sin^5(πt/60)).
        Changing it rescales time for all three terms together; the whole curve
        repeats after 12 periods (120 s with the paper's value).
    center : tuple of 2 floats
        (c_x, c_y) added to (x_d, y_d); paper (0, −1).
    height : float
        z_d; paper 0.5.
    attitude : tuple of 3 floats, keyword-only
        (φ_d, θ_d, ψ_d); paper 0.1 each.

    Notes
    -----
    With ω = 2π/period and v = ω/12,

    π1'  = −ω sin(ωt) e^{cos ωt} + 8ω sin(4ωt) − 5v sin^4(vt) cos(vt),
    π1'' = ω² (sin²(ωt) − cos(ωt)) e^{cos ωt} + 32ω² cos(4ωt)
           − 5v² (4 sin³(vt) cos²(vt) − sin^5(vt)),

    and the product rule gives x_d', x_d'', y_d', y_d''.
    """

    amplitude: float = 0.5
    period: float = 10.0
    center: tuple[float, float] = (0.0, -1.0)
    height: float = 0.5

    name: ClassVar[str] = "butterfly"

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(self, "amplitude", real_number("amplitude", self.amplitude))
        _set(self, "period", positive_number("period", self.period))
        _set(self, "center", _finite_tuple("center", self.center, 2))
        _set(self, "height", real_number("height", self.height))

    def _translational(self, t):
        a = self.amplitude
        w = 2.0 * math.pi / self.period
        v = w / 12.0
        s, c = np.sin(w * t), np.cos(w * t)
        e = np.exp(c)
        s4, c4 = np.sin(4.0 * w * t), np.cos(4.0 * w * t)
        sv, cv = np.sin(v * t), np.cos(v * t)

        p = e - 2.0 * c4 - sv**5
        dp = -w * s * e + 8.0 * w * s4 - 5.0 * v * sv**4 * cv
        ddp = (
            w * w * (s * s - c) * e
            + 32.0 * w * w * c4
            - 5.0 * v * v * (4.0 * sv**3 * cv * cv - sv**5)
        )

        cx, cy = self.center
        x = cx + a * s * p
        y = cy + a * c * p
        dx = a * (w * c * p + s * dp)
        dy = a * (-w * s * p + c * dp)
        ddx = a * (-w * w * s * p + 2.0 * w * c * dp + s * ddp)
        ddy = a * (-w * w * c * p - 2.0 * w * s * dp + c * ddp)
        return (x, y, self.height), (dx, dy, 0.0), (ddx, ddy, 0.0)

    def paper_initial_state(self) -> np.ndarray:
        """Γ0 printed in Section V-B (interleaved): [-0.4, 0, -0.5, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0].

        Returns
        -------
        ndarray of shape (12,)
            The printed vector; it does not depend on the parameters.
        """
        return np.array([-0.4, 0.0, -0.5, 0.0, 0.3, 0.0, -0.1, 0.0, 0.3, 0.0, 0.4, 0.0])


@dataclass(frozen=True)
class Lissajous(Reference):
    """Lissajous reference of Section V-C.

    x_d = c_x + A_x sin(f_x t + ϕ_x),  y_d = c_y + A_y sin(f_y t + ϕ_y),  z_d = h;
    the paper has x_d = sin(3t + 1.5π), y_d = sin(2t), z_d = 0.5.

    Parameters
    ----------
    amplitude : tuple of 2 floats
        (A_x, A_y); paper (1, 1).
    frequency : tuple of 2 floats
        (f_x, f_y) in rad/s; paper (3, 2).
    phase : tuple of 2 floats
        (ϕ_x, ϕ_y) in rad; paper (1.5π, 0).
    center : tuple of 2 floats
        (c_x, c_y); paper (0, 0).
    height : float
        z_d; paper 0.5.
    attitude : tuple of 3 floats, keyword-only
        (φ_d, θ_d, ψ_d); paper 0.1 each.

    Notes
    -----
    ẋ_d = A_x f_x cos(f_x t + ϕ_x), ẍ_d = −A_x f_x² sin(f_x t + ϕ_x); same for y.
    """

    amplitude: tuple[float, float] = (1.0, 1.0)
    frequency: tuple[float, float] = (3.0, 2.0)
    phase: tuple[float, float] = (1.5 * math.pi, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    height: float = 0.5

    name: ClassVar[str] = "lissajous"

    def __post_init__(self) -> None:
        super().__post_init__()
        for attr in ("amplitude", "frequency", "phase", "center"):
            _set(self, attr, _finite_tuple(attr, getattr(self, attr), 2))
        _set(self, "height", real_number("height", self.height))

    def _translational(self, t):
        out_p, out_v, out_a = [], [], []
        for amp, f, ph, c0 in zip(self.amplitude, self.frequency, self.phase, self.center):
            arg = f * t + ph
            s, c = np.sin(arg), np.cos(arg)
            out_p.append(c0 + amp * s)
            out_v.append(amp * f * c)
            out_a.append(-amp * f * f * s)
        return (
            (out_p[0], out_p[1], self.height),
            (out_v[0], out_v[1], 0.0),
            (out_a[0], out_a[1], 0.0),
        )

    def paper_initial_state(self) -> np.ndarray:
        """Γ0 printed in Section V-C (interleaved): [-0.4, 0, 0.4, 0, 0.35, 0, -0.1, 0, 0.3, 0, 0.4, 0].

        Returns
        -------
        ndarray of shape (12,)
            The printed vector; it does not depend on the parameters.
        """
        return np.array([-0.4, 0.0, 0.4, 0.0, 0.35, 0.0, -0.1, 0.0, 0.3, 0.0, 0.4, 0.0])


# --------------------------------------------------------------------------- extras


@dataclass(frozen=True, init=False)
class Hover(Reference):
    """Constant set-point Γd = [x, y, z, φ_d, θ_d, ψ_d] (not in the paper).

    Parameters
    ----------
    setpoint : tuple of 3 floats
        (x, y, z) in m; default (0, 0, 0.5), the paper's z_d.
    attitude : tuple of 3 floats, keyword-only
        (φ_d, θ_d, ψ_d); default 0.1 each as in the paper.
    position : tuple of 3 floats, keyword-only, deprecated
        The former name of ``setpoint`` (a DeprecationWarning): as a field it hid the method
        :meth:`Reference.position` of every reference, so ``Hover().position(t)`` failed.

    Notes
    -----
    Default initial state (interleaved): the set-point shifted by
    :data:`EXTRA_POSITION_OFFSET` = (−0.4, 0.4, −0.2), at rest, with the paper's
    initial attitude (−0.1, 0.3, 0.4): [-0.4, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0]
    for the default set-point. The tracking error is ε = Γ1 − Γd, eq. (6).
    """

    setpoint: tuple[float, float, float] = (0.0, 0.0, 0.5)

    name: ClassVar[str] = "hover"
    deprecated_keywords: ClassVar[tuple[str, ...]] = ("position",)

    def __init__(self, setpoint=(0.0, 0.0, 0.5), *, attitude=PAPER_ATTITUDE, position=None) -> None:
        if position is not None:
            warnings.warn("Hover(position=...) is deprecated; the set-point is Hover(setpoint=...) "
                          "(Hover.position(t) is the reference's method)", DeprecationWarning, stacklevel=2)
            setpoint = position
        _set(self, "setpoint", setpoint)
        _set(self, "attitude", attitude)
        self.__post_init__()

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(self, "setpoint", _finite_tuple("setpoint", self.setpoint, 3))

    def _translational(self, t):
        return tuple(self.setpoint), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Circle(Reference):
    """Horizontal circle (not in the paper).

    x_d = c_x + r cos(ωt),  y_d = c_y + r sin(ωt),  z_d = h.

    Parameters
    ----------
    radius : float
        r in m; default 1.
    angular_speed : float
        ω in rad/s; default 0.5 (period 4π ≈ 12.6 s, speed 0.5 m/s).
    center : tuple of 2 floats
        (c_x, c_y); default (0, 0).
    height : float
        z_d; default 0.5 (the paper's).
    attitude : tuple of 3 floats, keyword-only
        (φ_d, θ_d, ψ_d); default 0.1 each.

    Notes
    -----
    ẋ_d = −rω sin(ωt), ẏ_d = rω cos(ωt), ẍ_d = −rω² cos(ωt), ÿ_d = −rω² sin(ωt).
    Default initial state: Γd(0) = (c_x + r, c_y, h) shifted by
    :data:`EXTRA_POSITION_OFFSET`, at rest, with the paper's initial attitude;
    for the defaults [0.6, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0].
    """

    radius: float = 1.0
    angular_speed: float = 0.5
    center: tuple[float, float] = (0.0, 0.0)
    height: float = 0.5

    name: ClassVar[str] = "circle"

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(self, "radius", real_number("radius", self.radius))
        _set(self, "angular_speed", real_number("angular_speed", self.angular_speed))
        _set(self, "center", _finite_tuple("center", self.center, 2))
        _set(self, "height", real_number("height", self.height))

    def _horizontal(self, t):
        r, w = self.radius, self.angular_speed
        s, c = np.sin(w * t), np.cos(w * t)
        cx, cy = self.center
        return (
            (cx + r * c, cy + r * s),
            (-r * w * s, r * w * c),
            (-r * w * w * c, -r * w * w * s),
        )

    def _translational(self, t):
        (x, y), (dx, dy), (ddx, ddy) = self._horizontal(t)
        return (x, y, self.height), (dx, dy, 0.0), (ddx, ddy, 0.0)


@dataclass(frozen=True)
class FigureEight(Reference):
    """Figure-eight, a lemniscate of Gerono (not in the paper).

    x_d = c_x + a sin(ωt),  y_d = c_y + a sin(ωt) cos(ωt) = c_y + (a/2) sin(2ωt),  z_d = h.

    Parameters
    ----------
    amplitude : float
        a in m; default 1 (x spans [−1, 1], y spans [−0.5, 0.5]).
    angular_speed : float
        ω in rad/s; default 0.5 (period 4π ≈ 12.6 s).
    center : tuple of 2 floats
        (c_x, c_y); default (0, 0).
    height : float
        z_d; default 0.5.
    attitude : tuple of 3 floats, keyword-only
        (φ_d, θ_d, ψ_d); default 0.1 each.

    Notes
    -----
    ẋ_d = aω cos(ωt), ẍ_d = −aω² sin(ωt), ẏ_d = aω cos(2ωt), ÿ_d = −2aω² sin(2ωt).
    Default initial state: Γd(0) = (c_x, c_y, h) shifted by
    :data:`EXTRA_POSITION_OFFSET`, at rest, with the paper's initial attitude;
    for the defaults [-0.4, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0].
    """

    amplitude: float = 1.0
    angular_speed: float = 0.5
    center: tuple[float, float] = (0.0, 0.0)
    height: float = 0.5

    name: ClassVar[str] = "figure-eight"

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(self, "amplitude", real_number("amplitude", self.amplitude))
        _set(self, "angular_speed", real_number("angular_speed", self.angular_speed))
        _set(self, "center", _finite_tuple("center", self.center, 2))
        _set(self, "height", real_number("height", self.height))

    def _translational(self, t):
        a, w = self.amplitude, self.angular_speed
        s, c = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2.0 * w * t), np.cos(2.0 * w * t)
        cx, cy = self.center
        return (
            (cx + a * s, cy + a * s * c, self.height),
            (a * w * c, a * w * c2, 0.0),
            (-a * w * w * s, -2.0 * a * w * w * s2, 0.0),
        )


@dataclass(frozen=True)
class Helix(Circle):
    """Helix: the :class:`Circle` with z rising linearly (not in the paper).

    x_d = c_x + r cos(ωt),  y_d = c_y + r sin(ωt),  z_d = z0 + v_z t.

    Parameters
    ----------
    radius, angular_speed, center
        As for :class:`Circle` (defaults 1, 0.5 rad/s, (0, 0)).
    height : float
        z0, the height at t = 0; default 0.5.
    climb_rate : float
        v_z in m/s; default 0.05 (z_d = 3.5 m at t = 60 s).
    attitude : tuple of 3 floats, keyword-only
        (φ_d, θ_d, ψ_d); default 0.1 each.

    Notes
    -----
    ż_d = v_z, z̈_d = 0; the horizontal derivatives are those of the circle.
    Default initial state as for :class:`Circle`:
    [0.6, 0, 0.4, 0, 0.3, 0, -0.1, 0, 0.3, 0, 0.4, 0] for the defaults.
    """

    climb_rate: float = 0.05

    name: ClassVar[str] = "helix"

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(self, "climb_rate", real_number("climb_rate", self.climb_rate))

    def _translational(self, t):
        (x, y), (dx, dy), (ddx, ddy) = self._horizontal(t)
        return (x, y, self.height + self.climb_rate * t), (dx, dy, self.climb_rate), (ddx, ddy, 0.0)


# --------------------------------------------------------------------------- registry

#: Name → class of every available reference.
REFERENCES: dict[str, type[Reference]] = {
    cls.name: cls for cls in (Butterfly, Lissajous, Hover, Circle, FigureEight, Helix)
}


def reference_names() -> list[str]:
    """Names accepted by :func:`make_reference`.

    Returns
    -------
    list of str
        ``["butterfly", "lissajous", "hover", "circle", "figure-eight", "helix"]``.
    """
    return list(REFERENCES)


def make_reference(name_or_reference: str | Reference | type[Reference], **kwargs) -> Reference:
    """Build a reference from its name (or pass an existing one through).

    Parameters
    ----------
    name_or_reference : str, Reference or Reference subclass
        A name from :func:`reference_names` (case-insensitive; ``_`` and ``-``
        are interchangeable), a :class:`Reference` instance (returned as is, or
        a copy with ``kwargs`` replaced), or a :class:`Reference` subclass.
    **kwargs
        Constructor parameters, e.g. ``make_reference("circle", radius=2.0)``.

    Returns
    -------
    Reference

    Raises
    ------
    ValueError
        For an unknown name (the message lists the valid names) or an unknown
        or invalid parameter.

    Notes
    -----
    The paper's references are "butterfly" (Section V-B) and "lissajous"
    (Section V-C); the controllers track them through ε = Γ1 − Γd, eq. (6).
    """
    if isinstance(name_or_reference, Reference):
        if not kwargs:
            return name_or_reference
        cls = type(name_or_reference)
        build = lambda: dataclasses.replace(name_or_reference, **kwargs)  # noqa: E731
    elif isinstance(name_or_reference, type) and issubclass(name_or_reference, Reference):
        cls = name_or_reference
        build = lambda: cls(**kwargs)  # noqa: E731
    elif isinstance(name_or_reference, str):
        key = name_or_reference.strip().lower().replace("_", "-")
        if key not in REFERENCES:
            raise ValueError(
                f"unknown reference {name_or_reference!r}; valid names: "
                + ", ".join(reference_names())
            )
        cls = REFERENCES[key]
        build = lambda: cls(**kwargs)  # noqa: E731
    else:
        raise ValueError(
            f"reference must be a name or a Reference, got {type(name_or_reference).__name__}; "
            "valid names: " + ", ".join(reference_names())
        )

    valid = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in kwargs if k not in valid and k not in cls.deprecated_keywords]
    if unknown:
        raise ValueError(
            f"reference {cls.name!r} has no parameter {unknown[0]!r}; valid parameters: "
            + ", ".join(valid)
        )
    return build()


# --------------------------------------------------------------------------- state order


def check_state_order(order, name: str = "order") -> str:
    """``order`` as one of :data:`STATE_ORDERS` (case and surrounding blanks ignored); a
    ValueError naming ``name`` (the caller's keyword) for anything else, a non-string included."""
    key = order.strip().lower() if isinstance(order, str) else None
    if key not in STATE_ORDERS:
        raise ValueError(f"{name} must be 'interleaved' or 'grouped', got {order!r}")
    return key


def _check_state(values, what: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} needs 12 numbers, got {values!r}") from None
    if arr.ndim != 1:
        if arr.ndim == 0:
            raise ValueError(f"{what} needs 12 numbers, got a single number")
        raise ValueError(f"{what} needs 12 numbers in a flat list, got an array of shape {arr.shape}")
    if arr.size != 12:
        raise ValueError(f"{what} needs 12 numbers, got {arr.size}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"{what} has a non-finite entry at index {int(bad[0])}")
    return arr


def initial_state_from_order(values: Sequence[float], order: str = "interleaved") -> np.ndarray:
    """Convert a 12-vector to the GROUPED layout [Γ1; Γ2] of model (5).

    Parameters
    ----------
    values : sequence of 12 floats
        The state in the given order.
    order : {"interleaved", "grouped"}
        ``"interleaved"``: [x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇], the reading of the
        paper's printed Γ0 (Sections V-B, V-C). ``"grouped"``: already
        [x, y, z, φ, θ, ψ, ẋ, ẏ, ż, φ̇, θ̇, ψ̇] (Section IV's Γ0 = [Γ1ᵀ, Γ2ᵀ]ᵀ).

    Returns
    -------
    ndarray of shape (12,)
        [x, y, z, φ, θ, ψ, ẋ, ẏ, ż, φ̇, θ̇, ψ̇], a new float64 array.

    Raises
    ------
    ValueError
        Unless ``values`` holds exactly 12 finite numbers, or for an unknown order.

    Notes
    -----
    The tracking error of eq. (6) is ε = Γ1 − Γd with Γ1 = state[:6].
    """
    order = check_state_order(order)
    arr = _check_state(values, "x0")
    if order == "grouped":
        return arr.copy()
    return np.concatenate([arr[0::2], arr[1::2]])


def initial_states_from_order(values, order: str = "interleaved") -> np.ndarray:
    """:func:`initial_state_from_order` for a batch: (N, 12) in ``order`` → (N, 12) grouped.

    All drones at once (a loop over the drones cost tens of microseconds per drone and call,
    several per cent of a short batch run); a drone with a non-finite entry raises the one-drone error, with
    the drone's index.
    """
    order = check_state_order(order)
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 12:
        raise ValueError(f"x0 must have shape (N, 12), got shape {arr.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if bad.size:
        _check_state(arr[bad[0]], f"x0 of drone {int(bad[0])}")
    if order == "grouped":
        return arr.copy()
    return np.concatenate([arr[:, 0::2], arr[:, 1::2]], axis=1)


def state_to_order(state: Sequence[float], order: str = "interleaved") -> np.ndarray:
    """Inverse of :func:`initial_state_from_order`: grouped state → ``order``.

    Parameters
    ----------
    state : sequence of 12 floats
        [x, y, z, φ, θ, ψ, ẋ, ẏ, ż, φ̇, θ̇, ψ̇].
    order : {"interleaved", "grouped"}

    Returns
    -------
    ndarray of shape (12,)

    Raises
    ------
    ValueError
        Unless ``state`` holds exactly 12 finite numbers, or for an unknown order.
    """
    order = check_state_order(order)
    arr = _check_state(state, "state")
    if order == "grouped":
        return arr.copy()
    out = np.empty(12)
    out[0::2] = arr[:6]
    out[1::2] = arr[6:]
    return out


# --------------------------------------------------------------------------- tables


def sample_reference_table(reference: Reference | str, times) -> np.ndarray:
    """Tabulate [Γd, Γ̇d, Γ̈d] at given times (for compiled kernels).

    Parameters
    ----------
    reference : Reference or str
        A reference, or a name for :func:`make_reference`.
    times : array_like, 1-D
        Sample times in seconds (e.g. ``k * dt`` for step k).

    Returns
    -------
    ndarray of shape (len(times), 18)
        C-contiguous float64; columns 0:6 are Γd, 6:12 Γ̇d and 12:18 Γ̈d, each in
        the order [x, y, z, φ, θ, ψ].

    Notes
    -----
    A kernel looks row k up at step k and forms ε = Γ1 − Γd of eq. (6).
    """
    ref = make_reference(reference)
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"times must be a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("times has a non-finite entry")
    pos, vel, acc = ref.evaluate(t)
    return np.ascontiguousarray(np.concatenate([pos, vel, acc], axis=-1))
