"""External disturbances δ(t) ∈ R^6 of the quadrotor model.

In the paper's model (5),

    Γ̇1 = Γ2,    Γ̇2 = Q(Γ2) + G(Γ1) u + δ(t),

the disturbance δ(t) = [δ_1, ..., δ_6]^T is added to the six acceleration channels
(ẍ, ÿ, z̈, φ̈, θ̈, ψ̈).  Section V applies the same δ_j to all six channels:

=====================  ============================================================
name                   δ_j(t)
=====================  ============================================================
``none``               0
``constant``           3
``sine``               3 sin(3t)
``hybrid``             5 + 6 sin(6πt + 1) + 8 sin(8πt) + 6 sin(10πt + 2)
``lissajous-hybrid``   6 + 2 sin(3πt + 1) + 3 sin(4πt) + 4 sin(5πt + 2)
=====================  ============================================================

and switches the sine and hybrid ones on after 2 s with a Heaviside factor ϑ(t - 2)
(Fig. 11(c)-(d)); see :class:`OnsetDisturbance` and :func:`make_disturbance`.

Every disturbance is a frozen dataclass with ``values(t)`` (vectorized over an array
of times, returning ``np.shape(t) + (6,)`` float64) and ``describe()``.  The
sinusoid family (zero, constant, sinusoid, sums of sinusoids, expressions that are
sums of sinusoids, per-channel combinations of those, and an onset of one) is what the
paper uses; the compiled loops read any disturbance as a table sampled at the RK4 stage
times (``quad_env.simulator.disturbance_table``), and the environments' random drones as
the arrays of :meth:`SinusoidSumDisturbance.as_arrays`.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from quad_env.checks import real_number, whole_number

from .expression import Expression, ExpressionError, parse_expression

__all__ = [
    "N_CHANNELS",
    "Disturbance",
    "NoDisturbance",
    "ConstantDisturbance",
    "SinusoidDisturbance",
    "SinusoidSumDisturbance",
    "ExpressionDisturbance",
    "PerChannelDisturbance",
    "OnsetDisturbance",
    "PAPER_DISTURBANCES",
    "paper_disturbance",
    "make_disturbance",
    "sample_hybrid_disturbance",
    "ExpressionError",
]

#: Number of disturbed acceleration channels of model (5): ẍ, ÿ, z̈, φ̈, θ̈, ψ̈.
N_CHANNELS = 6


# ----------------------------------------------------------------------------- helpers

def _times(t) -> np.ndarray:
    return np.asarray(t, dtype=np.float64)


def _is_real_number(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _channel_param(value, name: str) -> float | tuple[float, ...]:
    """A scalar (same on all channels, by :func:`quad_env.checks.real_number`) or a 6-vector of
    numbers (not strings or bools), validated and made hashable."""
    if np.ndim(value) == 0:
        return real_number(name, value)
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a number or a vector of {N_CHANNELS} numbers, got {value!r}")
    arr = raw.astype(np.float64)
    if arr.shape != (N_CHANNELS,):
        raise ValueError(f"{name} must be a scalar or a vector of {N_CHANNELS} values, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return tuple(float(x) for x in arr)


def _term_param(value, name: str):
    """(K,) shared by all channels or (6, K) per channel, as (nested) tuples."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim == 1:
        out = tuple(float(x) for x in arr)
    elif arr.ndim == 2 and arr.shape[0] == N_CHANNELS:
        out = tuple(tuple(float(x) for x in row) for row in arr)
    else:
        raise ValueError(f"{name} must have shape (K,) or ({N_CHANNELS}, K), got "
                         f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return out


def _to_6(param) -> np.ndarray:
    return np.broadcast_to(np.asarray(param, dtype=np.float64), (N_CHANNELS,)).copy()


def _fmt(x: float) -> str:
    """A short text for a number, as a multiple of pi when that is shorter and exact."""
    s = f"{x:.6g}"
    if float(s) == x:
        return s
    q = x / math.pi
    sq = f"{q:.6g}"
    if float(sq) * math.pi == x:
        return "pi" if sq == "1" else ("-pi" if sq == "-1" else f"{sq}*pi")
    return repr(float(x))


def _sine_text(offset: float, terms: Sequence[tuple[float, float, float]]) -> str:
    """``offset + a*sin(w*t + p) + ...`` as a parseable expression."""
    parts: list[str] = []
    if offset != 0.0 or not terms:
        parts.append(_fmt(offset))
    for a, w, p in terms:
        if a == 0.0:
            continue
        arg = "t" if w == 1.0 else f"{_fmt(w)}*t"
        if p != 0.0:
            arg += f" + {_fmt(p)}" if p > 0 else f" - {_fmt(-p)}"
        body = f"sin({arg})" if abs(a) == 1.0 else f"{_fmt(abs(a))}*sin({arg})"
        if not parts:
            parts.append(body if a > 0 else "-" + body)
        else:
            parts.append(("+ " if a > 0 else "- ") + body)
    if not parts:
        return "0"
    return " ".join(parts)


def _joined(texts: list[str]) -> str:
    """One text when all channels agree, else ``[c1, c2, c3, c4, c5, c6]``."""
    if all(x == texts[0] for x in texts):
        return texts[0]
    return "[" + ", ".join(texts) + "]"


def _check_onset(onset, name: str = "onset") -> float:
    return real_number(f"{name} [s]", onset, bound="nonnegative")


# -------------------------------------------------------------------------- base class

@dataclass(frozen=True)
class Disturbance:
    """Base class of the disturbances δ(t) ∈ R^6 of model (5).

    δ(t) is added to the accelerations Γ̇2 = [ẍ, ÿ, z̈, φ̈, θ̈, ψ̈] in (5).
    Subclasses implement :meth:`values` and :meth:`describe`.
    """

    def values(self, t) -> np.ndarray:
        """δ(t) at the time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time(s) in seconds, any shape.

        Returns
        -------
        numpy.ndarray
            float64 of shape ``np.shape(t) + (6,)``: the six channels of δ(t)
            (entering Γ̇2 of eq. (5)) along the last axis.
        """
        raise NotImplementedError

    def describe(self) -> str:
        """A short human-readable label, such as ``3*sin(3*t)`` or ``none``.

        Apart from ``none``, the label is an expression of ``t`` (or six of them in
        brackets when the channels differ) that :func:`make_disturbance` accepts.
        """
        return _joined([self.describe_channel(j) for j in range(N_CHANNELS)])

    def describe_channel(self, j: int) -> str:
        """Channel ``j`` of δ(t) as an expression of ``t``."""
        raise NotImplementedError

    def __call__(self, t) -> np.ndarray:
        """Same as :meth:`values`."""
        return self.values(t)


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """δ(t) = 0 (Figs. 4-6 and 13 of the paper)."""

    def values(self, t) -> np.ndarray:
        return np.zeros(np.shape(t) + (N_CHANNELS,), dtype=np.float64)

    def describe(self) -> str:
        return "none"

    def describe_channel(self, j: int) -> str:
        return "0"


@dataclass(frozen=True)
class ConstantDisturbance(Disturbance):
    """δ(t) = c, a constant (the paper's δ_j = 3 in Figs. 8-10 and 14(b)).

    Parameters
    ----------
    value : float or array_like of shape (6,)
        The same value on all six channels of (5), or one value per channel.
    """

    value: float | tuple[float, ...] = 0.0

    def __post_init__(self):
        object.__setattr__(self, "value", _channel_param(self.value, "value"))

    def values(self, t) -> np.ndarray:
        shape = np.shape(t) + (N_CHANNELS,)
        return np.array(np.broadcast_to(_to_6(self.value), shape), dtype=np.float64)

    def describe_channel(self, j: int) -> str:
        return _fmt(_to_6(self.value)[j])


@dataclass(frozen=True)
class SinusoidDisturbance(Disturbance):
    """δ(t) = offset + amplitude · sin(ω t + phase) (the paper's 3 sin(3t)).

    Parameters
    ----------
    amplitude, angular_frequency : float or array_like of shape (6,)
        Amplitude and angular frequency ω in rad/s, shared or per channel.
    phase, offset : float or array_like of shape (6,), optional
        Phase in rad and constant offset; default 0.
    """

    amplitude: float | tuple[float, ...] = 0.0
    angular_frequency: float | tuple[float, ...] = 0.0
    phase: float | tuple[float, ...] = 0.0
    offset: float | tuple[float, ...] = 0.0

    def __post_init__(self):
        for name in ("amplitude", "angular_frequency", "phase", "offset"):
            object.__setattr__(self, name, _channel_param(getattr(self, name), name))

    def values(self, t) -> np.ndarray:
        tt = _times(t)[..., None]
        a, w = _to_6(self.amplitude), _to_6(self.angular_frequency)
        p, c = _to_6(self.phase), _to_6(self.offset)
        return c + a * np.sin(w * tt + p)

    def describe_channel(self, j: int) -> str:
        c, a, w, p = (_to_6(f)[j] for f in (self.offset, self.amplitude,
                                             self.angular_frequency, self.phase))
        return _sine_text(c, [(a, w, p)])


@dataclass(frozen=True)
class SinusoidSumDisturbance(Disturbance):
    """δ(t) = offset + Σ_k a_k sin(ω_k t + φ_k) (the paper's hybrid disturbances).

    Parameters
    ----------
    offset : float or array_like of shape (6,)
        Constant part, shared or per channel.
    amplitudes, angular_frequencies : array_like of shape (K,) or (6, K)
        Amplitudes a_k and angular frequencies ω_k (rad/s) of the K terms, shared by
        all channels (K,) or per channel (6, K).  A scalar counts as K = 1.
    phases : float or array_like of shape (K,) or (6, K), optional
        Phases φ_k in rad; default 0.

    Notes
    -----
    The terms are added in the order k = 1..K after the offset, the same order as in the
    environments' lane kernel (``quad_env.envs.kernels``), so both give identical
    floating-point results.
    K = 0 (empty arrays) is allowed and gives the constant ``offset``.
    """

    offset: float | tuple[float, ...] = 0.0
    amplitudes: tuple = ()
    angular_frequencies: tuple = ()
    phases: Any = 0.0

    def __post_init__(self):
        object.__setattr__(self, "offset", _channel_param(self.offset, "offset"))
        amps = _term_param(self.amplitudes, "amplitudes")
        freqs = _term_param(self.angular_frequencies, "angular_frequencies")
        k_a = np.shape(amps)[-1] if np.ndim(amps) else 0
        phases = self.phases
        if np.ndim(phases) == 0:
            phases = np.full(k_a, float(np.asarray(phases, dtype=np.float64)))
        phases = _term_param(phases, "phases")
        ks = {np.shape(x)[-1] if len(x) else 0 for x in (amps, freqs, phases)}
        if len(ks) != 1:
            raise ValueError(
                "amplitudes, angular_frequencies and phases must have the same number "
                f"of terms K, got shapes {np.shape(amps)}, {np.shape(freqs)}, "
                f"{np.shape(phases)}")
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "angular_frequencies", freqs)
        object.__setattr__(self, "phases", phases)

    @property
    def n_terms(self) -> int:
        """The number K of sinusoidal terms."""
        return self.as_arrays()[1].shape[1]

    @property
    def per_channel(self) -> bool:
        """True when some parameter differs between channels."""
        return (not isinstance(self.offset, float)
                or any(np.ndim(x) == 2 for x in (self.amplitudes,
                                                 self.angular_frequencies, self.phases)))

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-channel arrays (the environments' random drones are given to the kernels so).

        Returns
        -------
        offset : numpy.ndarray, shape (6,)
        amplitudes, frequencies, phases : numpy.ndarray, shape (6, K)
            C-contiguous float64 (new arrays; the disturbance stays immutable).
        """
        offset = _to_6(self.offset)
        out = []
        for x in (self.amplitudes, self.angular_frequencies, self.phases):
            arr = np.asarray(x, dtype=np.float64)
            if arr.ndim == 1:  # shared by the channels: (K,) -> (1, K)
                arr = arr[None, :]
            out.append(np.array(np.broadcast_to(arr, (N_CHANNELS, arr.shape[1])),
                                dtype=np.float64, order="C"))  # writable copy
        return (offset, out[0], out[1], out[2])

    def values(self, t) -> np.ndarray:
        tt = _times(t)[..., None]
        offset, amps, freqs, phases = self.as_arrays()
        out = np.broadcast_to(offset, tt.shape[:-1] + (N_CHANNELS,)).copy()
        for k in range(amps.shape[1]):
            out += amps[:, k] * np.sin(freqs[:, k] * tt + phases[:, k])
        return out

    def describe_channel(self, j: int) -> str:
        offset, amps, freqs, phases = self.as_arrays()
        return _sine_text(offset[j], list(zip(amps[j], freqs[j], phases[j])))


@dataclass(frozen=True)
class ExpressionDisturbance(Disturbance):
    """δ_j(t) = f(t) on all six channels for a user-given expression f.

    Parameters
    ----------
    expression : str or Expression
        Parsed with :func:`quad_env.expression.parse_expression`; for example
        ``"5+6*sin(6*pi*t+1)+8*sin(8*pi*t)+6*sin(10*pi*t+2)"``.

    Raises
    ------
    ExpressionError
        When the text is refused, or (from :meth:`values`) when f is not finite.
    """

    expression: Expression | str = "0"

    def __post_init__(self):
        object.__setattr__(self, "expression", parse_expression(self.expression))

    def values(self, t) -> np.ndarray:
        v = np.asarray(self.expression(t), dtype=np.float64)
        return np.repeat(v[..., None], N_CHANNELS, axis=-1)

    def describe(self) -> str:
        return self.expression.text

    def describe_channel(self, j: int) -> str:
        return self.expression.text


@dataclass(frozen=True)
class PerChannelDisturbance(Disturbance):
    """Channel j of δ(t) taken from the j-th of six disturbances.

    Parameters
    ----------
    channels : tuple of six Disturbance
        ``channels[j].values(t)[..., j]`` is channel j (ẍ, ÿ, z̈, φ̈, θ̈, ψ̈ of (5)).
    """

    channels: tuple = ()

    def __post_init__(self):
        channels = tuple(self.channels)
        if len(channels) != N_CHANNELS:
            raise ValueError(f"PerChannelDisturbance needs {N_CHANNELS} channels, got "
                             f"{len(channels)}")
        for j, ch in enumerate(channels):
            if not isinstance(ch, Disturbance):
                raise TypeError(f"channel {j} must be a Disturbance, got "
                                f"{type(ch).__name__}")
        object.__setattr__(self, "channels", channels)

    def values(self, t) -> np.ndarray:
        out = np.empty(np.shape(t) + (N_CHANNELS,), dtype=np.float64)
        for j, ch in enumerate(self.channels):
            out[..., j] = ch.values(t)[..., j]
        return out

    def describe_channel(self, j: int) -> str:
        return self.channels[j].describe_channel(j)


@dataclass(frozen=True)
class OnsetDisturbance(Disturbance):
    """δ(t) = ϑ(t - onset_time) · inner(t), switched on at ``onset_time``.

    ϑ is the Heaviside step (ϑ(0) = 1): the disturbance is zero for
    ``t < onset_time`` and equals ``inner`` for ``t >= onset_time``.  The paper
    switches its sine and hybrid disturbances on after 2 s (Fig. 11(c)-(d)).

    Parameters
    ----------
    inner : Disturbance
    onset_time : float
        Finite, in seconds.

    Notes
    -----
    ``inner`` is evaluated only at the times ``t >= onset_time``.
    """

    inner: Disturbance = NoDisturbance()
    onset_time: float = 0.0

    def __post_init__(self):
        if not isinstance(self.inner, Disturbance):
            raise TypeError(f"inner must be a Disturbance, got {type(self.inner).__name__}")
        object.__setattr__(self, "onset_time", real_number("onset_time", self.onset_time))

    def values(self, t) -> np.ndarray:
        tt = _times(t)
        on = tt >= self.onset_time
        out = np.zeros(tt.shape + (N_CHANNELS,), dtype=np.float64)
        if on.all():
            out[...] = self.inner.values(tt)
        elif on.any():
            out[on] = self.inner.values(tt[on])
        return out

    def describe_channel(self, j: int) -> str:
        return f"heaviside(t - {_fmt(self.onset_time)})*({self.inner.describe_channel(j)})"


# ------------------------------------------------------------------- paper's presets

#: The disturbances of Section V (the same δ_j on all six channels).
PAPER_DISTURBANCES: dict[str, Disturbance] = {
    "none": NoDisturbance(),
    "constant": ConstantDisturbance(3.0),
    "sine": SinusoidSumDisturbance(0.0, (3.0,), (3.0,), (0.0,)),
    "hybrid": SinusoidSumDisturbance(
        5.0, (6.0, 8.0, 6.0), (6.0 * math.pi, 8.0 * math.pi, 10.0 * math.pi),
        (1.0, 0.0, 2.0)),
    "lissajous-hybrid": SinusoidSumDisturbance(
        6.0, (2.0, 3.0, 4.0), (3.0 * math.pi, 4.0 * math.pi, 5.0 * math.pi),
        (1.0, 0.0, 2.0)),
}


def _preset_key(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def paper_disturbance(name: str, onset: float | None = None) -> Disturbance:
    """One of the paper's disturbances by name, optionally switched on at ``onset``.

    Parameters
    ----------
    name : {"none", "constant", "sine", "hybrid", "lissajous-hybrid"}
        Underscores and upper case are accepted (``"Lissajous_Hybrid"``).
    onset : float, optional
        Heaviside switch-on time in s (the paper uses 2 for Fig. 11(c)-(d)).

    Raises
    ------
    ValueError
        For an unknown name or an invalid onset.
    """
    key = _preset_key(name)
    if key not in PAPER_DISTURBANCES:
        raise ValueError(f"unknown disturbance {name!r}; the paper's are "
                         f"{', '.join(PAPER_DISTURBANCES)}")
    return make_disturbance(PAPER_DISTURBANCES[key], onset=onset)


# ---------------------------------------------------------------------------- factory

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


def _split_channels(body: str) -> list[str]:
    """Split ``e1, e2, ...`` at top-level commas, else at whitespace."""
    parts, depth, start = [], 0, 0
    has_top_comma = False
    for i, ch in enumerate(body):
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(body[start:i])
            start = i + 1
            has_top_comma = True
    parts.append(body[start:])
    if not has_top_comma:
        parts = body.split()
    return [p.strip() for p in parts]


def _from_string(spec: str) -> Disturbance:
    text = spec.strip()
    key = _preset_key(text)
    if key in PAPER_DISTURBANCES:
        return PAPER_DISTURBANCES[key]
    if text.startswith("[") and text.endswith("]"):
        items = _split_channels(text[1:-1])
        if len(items) != N_CHANNELS or any(not x for x in items):
            raise ExpressionError(
                f"a per-channel disturbance needs {N_CHANNELS} comma- or space-separated "
                f"expressions in brackets, got {len([x for x in items if x])} in "
                f"{text[:80]!r}")
        channels = tuple(_from_string(x) for x in items)
        if all(isinstance(c, (NoDisturbance, ConstantDisturbance)) for c in channels):
            return ConstantDisturbance(tuple(
                float(c.values(0.0)[j]) for j, c in enumerate(channels)))
        return PerChannelDisturbance(channels)
    try:
        expr = parse_expression(text)
    except ExpressionError as exc:
        if _IDENTIFIER.fullmatch(text):  # most likely a misspelt preset name
            raise ExpressionError(
                f"unknown disturbance {text[:80]!r}: not a named disturbance "
                f"({', '.join(PAPER_DISTURBANCES)}) and not an expression of t ({exc})"
            ) from None
        raise
    if expr.is_constant:
        value = float(expr(0.0))
        return NoDisturbance() if value == 0.0 else ConstantDisturbance(value)
    return ExpressionDisturbance(expr)


def make_disturbance(spec: Any = None, onset: float | None = None) -> Disturbance:
    """Build a disturbance δ(t) for model (5) from a loose specification.

    Parameters
    ----------
    spec : Disturbance, None, number, array_like of 6 numbers, sequence of 6 specs, \
Expression or str
        * a :class:`Disturbance`: returned as is;
        * ``None``, ``"none"``, ``0``, ``"0"``: :class:`NoDisturbance`;
        * a number: :class:`ConstantDisturbance` on all six channels;
          six numbers: one constant per channel;
        * a sequence of six other specs: :class:`PerChannelDisturbance`;
        * a name of :data:`PAPER_DISTURBANCES` (``"constant"``, ``"sine"``,
          ``"hybrid"``, ``"lissajous-hybrid"``);
        * ``"[e1, e2, e3, e4, e5, e6]"``: six expressions (or names), one per channel,
          separated by top-level commas or by whitespace;
        * any other string (or an :class:`Expression`): an expression of ``t``
          (see :mod:`quad_env.expression`) applied to all six channels, e.g.
          ``"5+6*sin(6*pi*t+1)+8*sin(8*pi*t)+6*sin(10*pi*t+2)"``.  An expression
          that does not depend on ``t`` gives a :class:`ConstantDisturbance`.
    onset : float, optional
        When given, the result is wrapped in :class:`OnsetDisturbance` (ϑ(t - onset),
        as in Fig. 11(c)-(d)); must be finite and >= 0.  Zero stays
        :class:`NoDisturbance`.

    Returns
    -------
    Disturbance

    Raises
    ------
    ExpressionError
        (a ValueError) when an expression is refused, with the parser's message.
    ValueError
        For an invalid onset or a malformed numeric spec.
    TypeError
        For a spec of an unsupported type.
    """
    if onset is not None:
        onset = _check_onset(onset)
    dist = _make(spec)
    if onset is None or isinstance(dist, NoDisturbance):
        return dist
    return OnsetDisturbance(dist, onset)


def _make(spec: Any) -> Disturbance:
    if isinstance(spec, Disturbance):
        return spec
    if spec is None:
        return NoDisturbance()
    if isinstance(spec, Expression):
        return _from_string(spec.text)
    if isinstance(spec, str):
        return _from_string(spec)
    if isinstance(spec, bool):
        raise TypeError("a disturbance cannot be given as a bool")
    if _is_real_number(spec) or isinstance(spec, np.ndarray) and spec.ndim == 0:
        value = float(spec)
        if not math.isfinite(value):
            raise ValueError(f"a constant disturbance must be finite, got {value}")
        return NoDisturbance() if value == 0.0 else ConstantDisturbance(value)
    if isinstance(spec, (Sequence, np.ndarray)):
        items = list(spec)
        if len(items) != N_CHANNELS:
            raise ValueError(f"a per-channel disturbance needs {N_CHANNELS} entries, got "
                             f"{len(items)}")
        if all(_is_real_number(x) for x in items):
            return ConstantDisturbance(tuple(float(x) for x in items))
        return PerChannelDisturbance(tuple(_make(x) for x in items))
    raise TypeError(f"cannot make a disturbance from {type(spec).__name__}")


# ------------------------------------------------------ compiled sinusoid-sum evaluation

# ------------------------------------------------------------------ random disturbances

def _check_range(r, name: str, lower: float | None = None) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in r)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {r!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ValueError(f"{name} must be finite with low <= high, got {r!r}")
    if lower is not None and lo < lower:
        raise ValueError(f"{name} must be >= {lower}, got {r!r}")
    return lo, hi


def sample_hybrid_disturbance(
    rng: np.random.Generator,
    offset_range: tuple[float, float] = (0.0, 6.0),
    amplitude_range: tuple[float, float] = (0.0, 8.0),
    frequency_range_hz: tuple[float, float] = (0.5, 5.0),
    n_terms: int = 3,
    per_channel: bool = False,
    channels: str | tuple = "all",
) -> SinusoidSumDisturbance:
    """Draw a random hybrid disturbance offset + Σ_k a_k sin(2π f_k t + φ_k).

    The defaults resemble the paper's hybrid disturbances (offsets 5 and 6, amplitudes
    2 to 8, frequencies 1.5 to 5 Hz, phases 0 to 2 rad).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness; the same generator state gives the same disturbance.
    offset_range : (float, float), default (0, 6)
        Uniform range of the offset.
    amplitude_range : (float, float), default (0, 8)
        Uniform range of each amplitude a_k.
    frequency_range_hz : (float, float), default (0.5, 5)
        Uniform range of each frequency f_k in Hz (ω_k = 2π f_k); must be >= 0.
    n_terms : int, default 3
        Number K >= 0 of sinusoidal terms.
    per_channel : bool, default False
        False: one draw shared by the six channels (as in the paper); True: an
        independent draw per channel (offset (6,), terms (6, K)).
    channels : "all", "xyz" or a tuple of channel names, default "all"
        The channels the disturbance acts on (x, y, z, phi, theta, psi); the others are
        zero. The draws do not depend on it (the same generator state gives the same values
        on the chosen channels).

    Returns
    -------
    SinusoidSumDisturbance

    Notes
    -----
    Draw order (fixed, for reproducibility): offset(s), amplitudes, frequencies,
    phases (uniform in [0, 2π)).
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    lo_c, hi_c = _check_range(offset_range, "offset_range")
    lo_a, hi_a = _check_range(amplitude_range, "amplitude_range")
    lo_f, hi_f = _check_range(frequency_range_hz, "frequency_range_hz", lower=0.0)
    n_terms = whole_number("n_terms", n_terms)
    shape = (N_CHANNELS, n_terms) if per_channel else (n_terms,)
    offset = rng.uniform(lo_c, hi_c, size=N_CHANNELS if per_channel else None)
    amps = rng.uniform(lo_a, hi_a, size=shape)
    freqs = 2.0 * math.pi * rng.uniform(lo_f, hi_f, size=shape)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=shape)
    mask = _channel_mask(channels)
    if not mask.all():
        offset = np.where(mask, np.broadcast_to(offset, (N_CHANNELS,)), 0.0)
        amps = np.where(mask[:, None], np.broadcast_to(amps, (N_CHANNELS, n_terms)), 0.0)
        freqs = np.array(np.broadcast_to(freqs, (N_CHANNELS, n_terms)))
        phases = np.array(np.broadcast_to(phases, (N_CHANNELS, n_terms)))
    return SinusoidSumDisturbance(offset, amps, freqs, phases)


_CHANNEL_NAMES = ("x", "y", "z", "phi", "theta", "psi")


def _channel_mask(channels) -> np.ndarray:
    """(6,) bool mask of ``channels`` ("all", "xyz" or channel names)."""
    if isinstance(channels, str):
        key = channels.strip().lower()
        if key == "all":
            return np.ones(N_CHANNELS, dtype=bool)
        if key == "xyz":
            return np.array([True, True, True, False, False, False])
        channels = (key,)
    try:
        names = [str(c).strip().lower() for c in channels]
    except TypeError:
        raise ValueError(f"channels must be 'all', 'xyz' or channel names, got {channels!r}") from None
    bad = [c for c in names if c not in _CHANNEL_NAMES]
    if bad or not names:
        raise ValueError(f"channels must be 'all', 'xyz' or names among {', '.join(_CHANNEL_NAMES)}, got {channels!r}")
    return np.array([c in names for c in _CHANNEL_NAMES])
