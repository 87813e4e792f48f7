"""The one check of a user's scalar parameter: a finite real number, optionally > 0 or >= 0.

Every check of a scalar parameter in the package calls :func:`real_number`: the controllers'
gains (:func:`controllers.activations.check_positive`), the plants' parameters
(:class:`quad_env.params.QuadrotorParams`, tau_m of :class:`quad_env.rotors.RotorVehicle`), the
references' and disturbances' numbers, the simulator's ``duration``, ``dt`` and
``divergence_limit``, the environments' keywords (:mod:`quad_env.envs.core`), the metrics'
``band``, the residual practice's hyperparameters and the command line's numeric options. So
they accept the same values and say the same thing about the rest. (Checks of other bounds,
such as a thrust-to-weight ratio > 1 or gamma in [0, 1], and of arrays are their callers' own.)

Accepted: a real number (``int``, ``float``, ``fractions.Fraction``, a NumPy integer or
floating scalar: whatever registers as :class:`numbers.Real`) or a 0-d NumPy array of integer
or floating dtype. Refused: ``bool`` (a flag, not a number, although Python counts it as an
int), strings (``"5"`` is text: parse it first), arrays of any other shape, NaN and
infinities, and values outside the bound asked for. :func:`whole_number` is the same for a
count (an integer, or a 0-d array of one; not a bool, not a float).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

#: The bounds :func:`real_number` checks, and how its message states them.
BOUNDS = {None: "", "positive": " > 0", "nonnegative": " >= 0"}


def real_number(name: str, value, *, bound: str | None = None, error=ValueError) -> float:
    """``value`` as a float, if it is a finite real number within ``bound``.

    Parameters
    ----------
    name : str
        The parameter's name as the user wrote it (a keyword, a symbol, a command-line flag):
        the message starts with it.
    value
        What the user passed (the accepted types are in the module docstring).
    bound : {None, "positive", "nonnegative"}
        ``"positive"``: > 0; ``"nonnegative"``: >= 0; ``None``: any finite number.
    error : callable
        Builds the exception from the message (``ValueError``; the command line passes its
        user-error type, which exits with status 2 and no traceback).

    Raises
    ------
    error
        ``"{name} must be a finite number{ > 0| >= 0}, got {value!r}"``, one line, for every
        refused value.
    """
    if bound not in BOUNDS:
        raise ValueError(f"bound must be one of {list(BOUNDS)}, got {bound!r}")
    number = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    if isinstance(value, np.ndarray):
        number = value.ndim == 0 and value.dtype.kind in "iuf"
    try:
        v = float(value) if number else math.nan
    except OverflowError:  # (an int or a Fraction beyond the floats)
        v = math.inf
    if not (math.isfinite(v) and (bound != "positive" or v > 0.0) and (bound != "nonnegative" or v >= 0.0)):
        raise error(f"{name} must be a finite number{BOUNDS[bound]}, got {value!r}")
    return v


def positive_number(name: str, value, *, error=ValueError) -> float:
    """:func:`real_number` with ``bound="positive"``: a finite real number > 0."""
    return real_number(name, value, bound="positive", error=error)


def whole_number(name: str, value, *, minimum: int = 0, unit: str = "", error=ValueError) -> int:
    """``value`` as an int, if it is an integer >= ``minimum``: an ``int``, a NumPy integer
    scalar or a 0-d array of integer dtype (not a ``bool``, not a float, however whole). The
    message: "``{name} must be an integer >= {minimum}{unit}, got {value!r}``"."""
    v = value
    if isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iu":
        v = v[()]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise error(f"{name} must be an integer >= {minimum}{unit}, got {value!r}")
    return int(v)
