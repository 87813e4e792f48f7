"""Counter-based Gaussian sensor noise, identical in single and batched environments.

Drawing per-step noise from one ``numpy.random.Generator`` per drone would cost a Python
call per drone and step. Instead each episode draws one 64-bit *noise key* from the
drone's generator at reset, and the noise of step k is a pure function of (key, k)
evaluated inside the compiled step kernel:

* ``uniform(key, c) = ((splitmix64(key + (c + 1) * 0x9E3779B97F4A7C15) >> 11) + 0.5) / 2^53``,
  a uniform number in (0, 1) (never 0 or 1); ``splitmix64`` is the finaliser of
  Steele, Lea and Flood's SplitMix64 (the mixing function of ``java.util.SplittableRandom``);
* the twelve standard normals of step k are ``n_j = Phi^-1(uniform(key, 12 k + j))``,
  j = 0..11, with Phi^-1 the inverse standard normal CDF computed by Wichura's algorithm
  AS241 (PPND16, relative accuracy about 1e-16): one uniform per normal, no rejection,
  a rational function in the central 85 % and one log and one square root in the tails.

The same key and step always give the same numbers, whichever environment (single or
vector, any batch size, any thread) evaluates them. :func:`gaussian_reference` is a
transcription with Python integers (:func:`reference_uniforms`) used by the tests to pin
the definition.
"""

from __future__ import annotations

import math

import numba
import numpy as np

GOLDEN_GAMMA = 0x9E3779B97F4A7C15
MIX1 = 0xBF58476D1CE4E5B9
MIX2 = 0x94D049BB133111EB
MASK64 = (1 << 64) - 1
INV_2_53 = 1.0 / float(1 << 53)

_U_GOLDEN = np.uint64(GOLDEN_GAMMA)
_U_MIX1 = np.uint64(MIX1)
_U_MIX2 = np.uint64(MIX2)
_U_ONE = np.uint64(1)
_U30 = np.uint64(30)
_U27 = np.uint64(27)
_U31 = np.uint64(31)
_U11 = np.uint64(11)


@numba.njit(cache=True, nogil=True, inline="always")
def _splitmix64(z):
    z = (z ^ (z >> _U30)) * _U_MIX1
    z = (z ^ (z >> _U27)) * _U_MIX2
    return z ^ (z >> _U31)


@numba.njit(cache=True, nogil=True, inline="always")
def counter_uniform(key, counter):
    """A uniform number in (0, 1) from (key, counter); key and counter are uint64."""
    h = _splitmix64(key + (counter + _U_ONE) * _U_GOLDEN)
    return (float(h >> _U11) + 0.5) * INV_2_53


@numba.njit(cache=True, nogil=True, inline="always")
def inverse_normal_cdf(p):
    """Phi^-1(p) for 0 < p < 1 (Wichura 1988, algorithm AS241 PPND16)."""
    q = p - 0.5
    if abs(q) <= 0.425:
        r = 0.180625 - q * q
        return q * (((((((2509.0809287301226727 * r + 33430.575583588128105) * r + 67265.770927008700853) * r
                         + 45921.953931549871457) * r + 13731.693765509461125) * r
                       + 1971.5909503065514427) * r + 133.14166789178437745) * r + 3.387132872796366608) \
            / (((((((5226.495278852854561 * r + 28729.085735721942674) * r + 39307.89580009271061) * r
                   + 21213.794301586595867) * r + 5394.1960214247511077) * r + 687.1870074920579083) * r
                + 42.313330701600911252) * r + 1.0)
    r = p if q < 0.0 else 1.0 - p
    r = math.sqrt(-math.log(r))
    if r <= 5.0:
        r -= 1.6
        val = (((((((7.7454501427834140764e-4 * r + 0.0227238449892691845833) * r + 0.24178072517745061177) * r
                   + 1.27045825245236838258) * r + 3.64784832476320460504) * r + 5.7694972214606914055) * r
                + 4.6303378461565452959) * r + 1.42343711074968357734) \
            / (((((((1.05075007164441684324e-9 * r + 5.475938084995344946e-4) * r + 0.0151986665636164571966) * r
                   + 0.14810397642748007459) * r + 0.68976733498510000455) * r + 1.6763848301838038494) * r
                + 2.05319162663775882187) * r + 1.0)
    else:
        r -= 5.0
        val = (((((((2.01033439929228813265e-7 * r + 2.71155556874348757815e-5) * r + 0.0012426609473880784386) * r
                   + 0.026532189526576123093) * r + 0.29656057182850489123) * r + 1.7848265399172913358) * r
                + 5.4637849111641143699) * r + 6.6579046435011037772) \
            / (((((((2.04426310338993978564e-15 * r + 1.4215117583164458887e-7) * r + 1.8463183175100546818e-5) * r
                   + 7.868691311456132591e-4) * r + 0.0148753612908506148525) * r + 0.13692988092273580531) * r
                + 0.59983220655588793769) * r + 1.0)
    return -val if q < 0.0 else val


@numba.njit(cache=True, nogil=True)
def step_normals(key, step, out):
    """The twelve standard normals of ``step`` for ``key`` written into ``out`` (12,)."""
    base = np.uint64(step) * np.uint64(12)
    for j in range(12):
        out[j] = inverse_normal_cdf(counter_uniform(key, base + np.uint64(j)))


@numba.njit(cache=True)
def _normals_table(key, first_step, n_steps, out):
    for k in range(n_steps):
        step_normals(key, first_step + k, out[k])


def gaussian_noise(key: int, n_steps: int, first_step: int = 0) -> np.ndarray:
    """Standard normals of steps ``first_step .. first_step + n_steps - 1``: shape (n_steps, 12).

    Parameters
    ----------
    key : int
        The episode's 64-bit noise key (0 <= key < 2**64).
    n_steps, first_step : int
        Which steps to evaluate.
    """
    key = int(key)
    if not 0 <= key <= MASK64:
        raise ValueError(f"noise key must lie in [0, 2**64), got {key}")
    out = np.empty((int(n_steps), 12))
    _normals_table(np.uint64(key), np.int64(first_step), int(n_steps), out)
    return out


def _splitmix64_py(z: int) -> int:
    z &= MASK64
    z = ((z ^ (z >> 30)) * MIX1) & MASK64
    z = ((z ^ (z >> 27)) * MIX2) & MASK64
    return z ^ (z >> 31)


def gaussian_reference(key: int, step: int) -> np.ndarray:
    """:func:`step_normals` with the uniforms computed from Python integers (for tests;
    :func:`reference_uniforms` lets a test apply an independent Phi^-1)."""
    return np.array([inverse_normal_cdf(u) for u in reference_uniforms(key, step)])


def reference_uniforms(key: int, step: int) -> list:
    """The twelve uniforms of (key, step), computed with Python integers."""
    out = []
    for j in range(12):
        h = _splitmix64_py(key + (12 * step + j + 1) * GOLDEN_GAMMA)
        out.append(((h >> 11) + 0.5) * INV_2_53)
    return out


def draw_noise_key(rng: np.random.Generator) -> int:
    """One 64-bit noise key from the episode's generator (one ``integers`` call)."""
    return int(rng.integers(0, 1 << 64, dtype=np.uint64))
