"""The paper's experiments of Section V as data: one scenario per run, one function per figure.

A :class:`Scenario` names everything a closed-loop run of
:func:`quad_env.simulator.simulate` needs (controller, reference, disturbance, onset,
initial state, T_p or c3); the simulation settings (dt, substeps, duration, tail) come
from :class:`~quad_env.experiments.settings.ReproduceSettings`. Each scenario also knows
the ``quadtrack simulate ... --json`` command line that reproduces its row of the
results table.

An :class:`Experiment` groups the scenarios of one or more figures of the paper.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field

import numpy as np

from controllers.registry import PAPER_COMPARISON
from controllers.registry import label as controller_label
from quad_env.checks import whole_number

#: The three schemes compared in every figure of Section V (the registry's).
COMPARED = PAPER_COMPARISON

DISTURBANCE_LABELS = {
    "none": "δ = 0",
    "constant": "δ = 3",
    "sine": "δ = 3 sin(3t)",
    "hybrid": "δ = 5 + 6 sin(6πt+1) + 8 sin(8πt) + 6 sin(10πt+2)",
    "lissajous-hybrid": "δ = 6 + 2 sin(3πt+1) + 3 sin(4πt) + 4 sin(5πt+2)",
}
DISTURBANCE_SHORT = {
    "none": "0",
    "constant": "3",
    "sine": "3 sin 3t",
    "hybrid": "hybrid",
    "lissajous-hybrid": "Lissajous hybrid",
}

#: The base vector of Fig. 7's initial states (interleaved order; the 12th entry, not
#: printed in the paper, is 0).
FIG7_BASE = (0.4, 0.0, 0.5, 0.0, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def fig7_initial_state(p: int) -> tuple:
    """Gamma_0^(p) of Fig. 7 (interleaved): 3 x 10^(p-1) x base for odd p, 7 x 10^(p-1) x base for even p."""
    p = whole_number("p", p, minimum=1)
    scale = (3.0 if p % 2 else 7.0) * 10.0 ** (p - 1)
    return tuple(float(scale * v) for v in FIG7_BASE)


def _num(value: float) -> str:
    """Shortest exact text of a float for a command line."""
    v = float(value)
    return repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run.

    Parameters
    ----------
    controller : str
        ``arptnsmc``, ``arptnsmc-const``, ``cntsmc`` or ``ftrznn``.
    reference : str
        ``butterfly`` or ``lissajous`` (any name of ``quad_env.references``).
    disturbance : str
        A paper disturbance name: ``none``, ``constant``, ``sine``, ``hybrid``,
        ``lissajous-hybrid``.
    onset : float or None
        Switch the disturbance on at this time (Heaviside), Fig. 11(c)-(d).
    x0 : tuple of 12 floats or None
        Initial state in the interleaved order; ``None`` is the paper's for the reference.
    tp : float or None
        T_p of ARPTNSMC (``None``: the paper's 2).
    c3 : float or None
        The constant gain of ``arptnsmc-const`` (``None``: the paper's 3).
    label : str
        Legend text; defaults to the controller's name.
    discretization : str
        ``"explicit"`` (the paper's law sampled and held) or ``"implicit"``
        (:mod:`controllers.implicit`).
    dt : float or None
        Control period [s] of this run; ``None`` is the settings'. The plant's RK4 step
        stays the settings' (dt / substeps): the run takes as many substeps as that needs.
    divergence_limit : float or None
        The simulator's divergence limit (``None``: its default, 1e6); from Fig. 7's largest
        initial state (kilometres from the reference) the state passes 1e6 within the first
        control step.
    """

    controller: str
    reference: str = "butterfly"
    disturbance: str = "none"
    onset: float | None = None
    x0: tuple | None = None
    tp: float | None = None
    c3: float | None = None
    label: str = ""
    discretization: str = "explicit"
    dt: float | None = None
    divergence_limit: float | None = None

    @property
    def name(self) -> str:
        """The legend label."""
        return self.label or controller_label(self.controller)

    @property
    def disturbance_label(self) -> str:
        """Short text of the disturbance for tables."""
        text = DISTURBANCE_SHORT.get(self.disturbance, self.disturbance)
        return text if self.onset is None else f"{text}, on at {self.onset:g} s"

    def controller_kwargs(self) -> dict:
        kw = {}
        if self.tp is not None:
            kw["tp"] = float(self.tp)
        if self.c3 is not None:
            kw["c3"] = float(self.c3)
        if self.discretization != "explicit":
            kw["discretization"] = self.discretization
        return kw

    def timing(self, settings) -> tuple:
        """(control period, RK4 substeps) of this run under ``settings``."""
        if self.dt is None:
            return float(settings.dt), int(settings.substeps)
        plant_step = settings.dt / settings.substeps
        return float(self.dt), max(1, int(round(self.dt / plant_step)))

    def build_controller(self):
        """A fresh controller of this scenario."""
        from controllers import make_controller

        return make_controller(self.controller, **self.controller_kwargs())

    def batch_key(self) -> tuple:
        """Scenarios with equal keys differ only by x0 and run in one batched call."""
        return (self.controller, self.reference, self.disturbance, self.onset, self.tp, self.c3,
                self.discretization, self.dt, self.divergence_limit)

    def initial_state(self) -> np.ndarray:
        """The interleaved initial state (12,)."""
        if self.x0 is not None:
            return np.asarray(self.x0, dtype=np.float64)
        from quad_env.references import make_reference

        return make_reference(self.reference).paper_initial_state()

    def simulate_argv(self, settings) -> list:
        """Arguments of ``quadtrack simulate`` (without the program name) for this run."""
        argv = ["simulate", "--controller", self.controller, "--trajectory", self.reference,
                "--disturbance", self.disturbance]
        if self.onset is not None:
            argv += ["--onset", _num(self.onset)]
        if self.x0 is not None:
            argv += ["--x0", " ".join(_num(v) for v in self.x0)]
        if self.tp is not None:
            argv += ["--tp", _num(self.tp)]
        if self.c3 is not None:
            argv += ["--c3", _num(self.c3)]
        if self.discretization != "explicit":
            argv += ["--discretization", self.discretization]
        if self.divergence_limit is not None:
            argv += ["--divergence-limit", _num(self.divergence_limit)]
        dt, substeps = self.timing(settings)
        argv += ["--duration", _num(settings.duration), "--dt", _num(dt),
                 "--substeps", str(substeps), "--tail-start", _num(settings.tail),
                 "--band", _num(settings.band), "--json"]
        return argv

    def command_line(self, settings) -> str:
        """The equivalent shell command."""
        return "quadtrack " + shlex.join(self.simulate_argv(settings))


@dataclass(frozen=True)
class Experiment:
    """The scenarios of one or more figures of the paper.

    Parameters
    ----------
    key : str
        Identifier (used for file names).
    title : str
        Heading in the report.
    figures : str
        The paper's figures it reproduces, e.g. ``"Figs. 4-6"``.
    scenarios : tuple of Scenario
    description : str
        One sentence for the report.
    """

    key: str
    title: str
    figures: str
    scenarios: tuple = field(default_factory=tuple)
    description: str = ""

    def find(self, **match) -> Scenario:
        """The single scenario whose fields equal ``match``."""
        found = [s for s in self.scenarios if all(getattr(s, k) == v for k, v in match.items())]
        if len(found) != 1:
            raise KeyError(f"{self.key}: {len(found)} scenarios match {match}")
        return found[0]


# ---------------------------------------------------------------------------------
# One function per figure
# ---------------------------------------------------------------------------------
def butterfly_nominal() -> Experiment:
    """Figs. 4-6: butterfly, delta = 0, the three schemes."""
    return Experiment("butterfly-nominal", "Butterfly, δ = 0", "Figs. 4-6",
                      tuple(Scenario(c, "butterfly", "none") for c in COMPARED),
                      "Paths, states, ‖s‖ and ‖ε‖ of the three schemes without disturbance.")


def butterfly_constant() -> Experiment:
    """Figs. 8-10: butterfly, delta = 3, the three schemes."""
    return Experiment("butterfly-constant", "Butterfly, δ = 3", "Figs. 8-10",
                      tuple(Scenario(c, "butterfly", "constant") for c in COMPARED),
                      "Paths, states, ‖s‖ and ‖ε‖ under the constant disturbance.")


def butterfly_time_varying(onset: float = 2.0) -> Experiment:
    """Fig. 11: butterfly, 3 sin 3t and the hybrid disturbance, from t = 0 and from ``onset``."""
    cases = (("sine", None), ("hybrid", None), ("sine", onset), ("hybrid", onset))
    return Experiment("butterfly-time-varying", "Butterfly, time-varying disturbances", "Fig. 11",
                      tuple(Scenario(c, "butterfly", d, onset=o) for d, o in cases for c in COMPARED),
                      f"‖ε‖ under 3 sin 3t and the hybrid disturbance, from t = 0 and switched on at {onset:g} s.")


def fuzzy_ablation(c3: float = 3.0) -> Experiment:
    """Fig. 12: ARPTNSMC with the fuzzy gain against the constant c3, butterfly, delta = 0."""
    return Experiment("fuzzy-ablation", "Fuzzy gain against constant c3", "Fig. 12",
                      (Scenario("arptnsmc", "butterfly", "none", label="ARPTNSMC, fuzzy ϱ"),
                       Scenario("arptnsmc-const", "butterfly", "none", c3=c3, label=f"ARPTNSMC, ϱ = c3 = {c3:g}")),
                      "Control inputs with the TSFLS gain ϱ and with ϱ replaced by the constant c3 (δ = 0).")


def initial_states(count: int = 4) -> Experiment:
    """Fig. 7(a): ARPTNSMC from the initial states Gamma_0^(1..count), butterfly, delta = 0."""
    return Experiment("initial-states", "Initial states Γ0^(p)", "Fig. 7(a)",
                      tuple(Scenario("arptnsmc", "butterfly", "none", x0=fig7_initial_state(p), label=f"Γ0^({p})")
                            for p in range(1, count + 1)),
                      "ARPTNSMC from Γ0^(p) = 3·10^(p-1)·b (p odd), 7·10^(p-1)·b (p even), "
                      "b = [0.4, 0, 0.5, 0, -0.3, 0, 0, ..., 0] (interleaved), δ = 0.")


def tp_sweep(tp_values=(1.0, 2.0, 3.0, 4.0)) -> Experiment:
    """Fig. 7(b): ARPTNSMC with several T_p, butterfly, paper initial state, delta = 0."""
    return Experiment("tp-sweep", "Predetermined parameter T_p", "Fig. 7(b)",
                      tuple(Scenario("arptnsmc", "butterfly", "none", tp=float(tp), label=f"T_p = {tp:g} s")
                            for tp in tp_values),
                      "ARPTNSMC with several T_p from the paper's initial state, δ = 0.")


def lissajous() -> Experiment:
    """Figs. 13-14: Lissajous reference, delta = 0, 3, 3 sin 3t and its hybrid disturbance."""
    cases = ("none", "constant", "sine", "lissajous-hybrid")
    return Experiment("lissajous", "Lissajous reference", "Figs. 13-14",
                      tuple(Scenario(c, "lissajous", d) for d in cases for c in COMPARED),
                      "Paths (δ = 0) and ‖ε‖ of the three schemes under four disturbances.")


def study_periods(settings) -> tuple:
    """The control periods of :func:`discretization_study`: the settings' own and its
    ``discretization_periods``, ascending."""
    return tuple(sorted({float(settings.dt), *(float(dt) for dt in settings.discretization_periods)}))


def discretization_study(settings) -> Experiment:
    """Explicit against implicit ARPTNSMC (issue 9): butterfly at every control period of
    ``settings.discretization_periods`` (delta = 0 and 3 sin 3t), Fig. 7's four initial
    states at the settings' period (divergence limit 1e12, so that the run from Gamma_0^(4),
    kilometres off, is not stopped in its first step), and the hybrid disturbance."""
    scenarios = []
    for disc in ("explicit", "implicit"):
        name = f"ARPTNSMC, {disc}"
        for dt in study_periods(settings):
            for dist in ("none", "sine"):
                scenarios.append(Scenario("arptnsmc", "butterfly", dist, label=name, discretization=disc, dt=dt))
        for p in range(1, 5):
            scenarios.append(Scenario("arptnsmc", "butterfly", "none", x0=fig7_initial_state(p),
                                      label=f"{name}, Γ0^({p})", discretization=disc, divergence_limit=1e12))
        scenarios.append(Scenario("arptnsmc", "butterfly", "hybrid", label=name, discretization=disc))
    return Experiment("discretization", "Explicit against implicit discretisation", "Theorems 1-3 sampled",
                      tuple(scenarios),
                      "The sampled ARPTNSMC with the explicit law (the continuous law held) and the implicit one "
                      "(controllers/implicit.py), at control periods "
                      + ", ".join(f"{1e3 * dt:g} ms" for dt in study_periods(settings))
                      + " (the plant's RK4 step kept at the settings'), and from Fig. 7's initial states.")


def paper_experiments(settings) -> tuple:
    """Every experiment of Section V, in the paper's order."""
    return (butterfly_nominal(), initial_states(), tp_sweep(settings.tp_values), butterfly_constant(),
            butterfly_time_varying(), fuzzy_ablation(), lissajous())
