"""The controller registry: one place for each controller's name, constructor, label and colour.

The CLI's choices, the environments' ``expert`` keyword, the figures and the reports all read
:data:`REGISTRY`. Adding a controller means writing its module (a
:class:`~controllers.compiled.CompiledController` with its records and lane kernel, which
registers the kernel with :func:`controllers.kernels.register_control`, or a six-channel law's
with :func:`controllers.kernels.register_channels`) and adding one
:class:`ControllerSpec` below.

Dynamics
--------
A spec says how to build its controller for each plant: ``factory`` for model (5)
(``dynamics="paper"``, None when it cannot run there) and ``rotor_factory(vehicle, **kwargs)``
for the rotor plant (``dynamics="rotors"``, :mod:`quad_env.rotors`): the paper's laws as
cascades (:mod:`controllers.cascade`), the geometric controller as it is.
:func:`make_controller` with ``dynamics=...`` picks one; a controller that cannot run on a
plant is a one-line ValueError.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from controllers.arptnsmc import ARPTNSMC, arptnsmc_constant
from controllers.base import Controller
from controllers.cascade import OUTER_ARPTNSMC, Cascade
from controllers.cntsmc import CNTSMC
from controllers.ftrznn import FTRZNN
from controllers.geometric import Geometric

DYNAMICS = ("paper", "rotors")


@dataclass(frozen=True)
class ControllerSpec:
    """One registered controller.

    Attributes
    ----------
    name : str
        The name users type (``--controller NAME``, ``expert="NAME"``).
    factory : callable or None
        ``factory(**kwargs) -> Controller`` on model (5); None: not on that plant.
    label : str
        Its name in tables and figure legends.
    color : str
        Its colour in figures (a matplotlib colour).
    description : str
        One line for ``--help`` and the docs.
    options : tuple of str
        CLI options that apply to it (``"tp"``, ``"c3"``, ``"discretization"``).
    rotor_factory : callable or None
        ``rotor_factory(vehicle, **kwargs) -> RotorController`` on the rotor plant; None: not
        on that plant.
    """

    name: str
    factory: Callable[..., Controller] | None
    label: str
    color: str
    description: str
    options: tuple = field(default_factory=tuple)
    rotor_factory: Callable[..., Controller] | None = None

    @property
    def dynamics(self) -> tuple:
        """The plants it runs on."""
        return tuple(d for d, f in (("paper", self.factory), ("rotors", self.rotor_factory)) if f is not None)

    def make(self, dynamics: str = "paper", vehicle=None, **kwargs) -> Controller:
        """The controller on ``dynamics`` (``vehicle``: the rotor plant's RotorVehicle or a preset's
        name, :func:`quad_env.rotors.make_vehicle`; default the crazyflie preset)."""
        if dynamics not in DYNAMICS:
            raise ValueError(f"unknown dynamics {dynamics!r}; choose one of {', '.join(DYNAMICS)}")
        if dynamics not in self.dynamics:
            raise ValueError(f"controller {self.name} runs on dynamics {' and '.join(self.dynamics)} only, "
                             f"not {dynamics}")
        if dynamics == "paper":
            return self.factory(**kwargs)
        from quad_env.rotors import RotorVehicle, make_vehicle

        if vehicle is None or isinstance(vehicle, str):
            vehicle = make_vehicle() if vehicle is None else make_vehicle(vehicle)
        elif not isinstance(vehicle, RotorVehicle):
            raise TypeError(f"vehicle must be a RotorVehicle or a vehicle's name, got {type(vehicle).__name__}")
        if "nominal" in kwargs:
            raise ValueError(f"controller {self.name} on the rotor plant takes its nominal model from the "
                             f"vehicle's body; give vehicle=make_vehicle(..., body=...) instead of nominal")
        return self.rotor_factory(vehicle, **kwargs)


CASCADE_KEYS = ("filter_frequency", "max_tilt", "speed_tau")


def _cascade(law_class, outer_overrides=None):
    """rotor_factory of a six-channel law: the cascade of two copies of it, the outer one with
    ``outer_overrides`` of its parameters (both built on the vehicle's body).

    Keyword arguments go to both laws, except ``outer`` (a dict of the outer law's own
    parameters, applied last) and :data:`CASCADE_KEYS` (the cascade's: command filter w_f,
    tilt limit, rotor-speed feedback tau_c)."""
    def factory(vehicle, **kwargs):
        own = {k: kwargs.pop(k) for k in CASCADE_KEYS if k in kwargs}
        outer_kw = kwargs.pop("outer", None) or {}
        if not isinstance(outer_kw, dict):
            raise TypeError(f"outer must be a dict of the outer law's parameters, got {outer_kw!r}")
        inner = law_class(nominal=vehicle.body, **kwargs)
        outer = law_class(nominal=vehicle.body, **{**kwargs, **(outer_overrides or {}), **outer_kw})
        return Cascade(outer, inner, vehicle, **own)
    return factory


REGISTRY: dict[str, ControllerSpec] = {spec.name: spec for spec in (
    ControllerSpec("arptnsmc", ARPTNSMC, "ARPTNSMC", "tab:blue",
                   "the paper's controller (18): fuzzy and dynamic adaptive gains, predefined time T_p",
                   options=("tp", "discretization"), rotor_factory=_cascade(ARPTNSMC, OUTER_ARPTNSMC)),
    ControllerSpec("arptnsmc-const", arptnsmc_constant, "ARPTNSMC, constant c3", "tab:purple",
                   "the ablation of Section V-B-3: the fuzzy gain replaced by a constant c3",
                   options=("tp", "c3", "discretization"), rotor_factory=_cascade(arptnsmc_constant, OUTER_ARPTNSMC)),
    ControllerSpec("cntsmc", CNTSMC, "CNTSMC", "tab:green",
                   "continuous nonsingular terminal SMC, the paper's comparison [33]",
                   options=("discretization",), rotor_factory=_cascade(CNTSMC)),
    ControllerSpec("ftrznn", FTRZNN, "FTRZNN", "tab:orange",
                   "fixed-time robust zeroing neural network, the paper's comparison [34]",
                   options=("discretization",), rotor_factory=_cascade(FTRZNN)),
    ControllerSpec("geometric", None, "geometric (Lee 2010)", "tab:red",
                   "the SE(3) tracking controller of Lee, Leok & McClamroch (2010); rotor plant only",
                   rotor_factory=Geometric),
)}

#: The three schemes compared in every figure of the paper's Section V.
PAPER_COMPARISON = ("arptnsmc", "cntsmc", "ftrznn")


def controller_names(dynamics: str | None = "paper") -> tuple:
    """The registered names that run on ``dynamics`` (default model (5); None: all), in
    registration order."""
    return tuple(n for n, s in REGISTRY.items() if dynamics is None or dynamics in s.dynamics)


def spec(name: str) -> ControllerSpec:
    """The spec of ``name`` (underscores read as dashes, case ignored); one-line ValueError if unknown."""
    key = str(name).strip().lower().replace("_", "-")
    if key not in REGISTRY:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(REGISTRY)}")
    return REGISTRY[key]


def make_controller(name: str, dynamics: str = "paper", vehicle=None, **kwargs) -> Controller:
    """Build a registered controller by name for ``dynamics`` (and ``vehicle`` on the rotor plant)
    with keyword arguments of its constructor."""
    return spec(name).make(dynamics, vehicle, **kwargs)


def label(name: str) -> str:
    """The table/legend label of a registered controller (the name itself if unknown)."""
    key = str(name).strip().lower().replace("_", "-")
    return REGISTRY[key].label if key in REGISTRY else str(name)


def color(name: str) -> str | None:
    """The figure colour of a registered controller (None if unknown)."""
    key = str(name).strip().lower().replace("_", "-")
    return REGISTRY[key].color if key in REGISTRY else None
