"""Takagi-Sugeno fuzzy logic system (TSFLS) of Section III-C: the fuzzy adaptive gain varrho.

Inputs chi_1 = |xi| and chi_2 = |xi'|. Fuzzification with Gaussian memberships (13),
``M(chi) = exp(-(chi - o1)^2 / (2 o2^2))``: four sets AZ, PS, PM, PL for chi_1 and three
sets PS, PM, PL for chi_2. Twelve rules "if chi_1 is A and chi_2 is B then
sigma = a chi_1 + b chi_2", two rule bases (the first where xi xi' >= 0, the second
otherwise), weighted-average ("wtaver") defuzzification
``varrho = sum_q w_q sigma_q / sum_q w_q`` with ``w_q = M_q(chi_1) M_q(chi_2)``.

Open points decided here (docs/PAPER_NOTES.md)
---------------------------------------
* The membership parameters (o1, o2) are drawn in Fig. 2 only. The defaults below place
  chi_1's four sets evenly on [0, 1] (centers 0, 1/3, 2/3, 1, width 0.15) and chi_2's
  three evenly on [0, 5] (centers 0, 2.5, 5, width 1), the ranges |s| and |s'| take in
  the paper's experiments; they are fields of :class:`FuzzyGainConfig`. Evenly spaced
  sets of one width are computed with one exponential per input: the same Gaussians,
  factored, with the factor common to all sets of the input left out, since the weighted
  average cancels it (:class:`UniformSets`); other layouts take the general path.
* For inputs beyond the universe every Gaussian weight underflows (0/0). The memberships
  are evaluated on the inputs clipped to the universe ``[0, chi1_max]``,
  ``[0, chi2_max]``; the rule consequents use the raw inputs, so varrho keeps growing
  with |xi| and stays finite and >= 0 for any finite input. Should all weights still be
  zero (a user's too narrow memberships), the rules are averaged with equal weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import overload

from quad_env.checks import positive_number
from quad_env.vecmath import fast_exp

# Rule q (0-based) reads "chi_1 is CHI1_SET[q] and chi_2 is CHI2_SET[q]", in the paper's
# order R1..R12: (PL,PL), (PL,PM), (PL,PS), (PM,PL), ..., (AZ,PS).
RULE_CHI1_SET = ("PL",) * 3 + ("PM",) * 3 + ("PS",) * 3 + ("AZ",) * 3
RULE_CHI2_SET = ("PL", "PM", "PS") * 4

#: First rule base (xi xi' >= 0): (a_q, b_q) of sigma_q = a_q chi_1 + b_q chi_2.
PAPER_RULE_BASE_1 = (
    (2.0, 1.0), (2.0, 0.8), (2.0, 0.6),
    (1.0, 0.4), (1.0, 0.2), (1.0, 0.1),
    (0.5, 0.08), (0.5, 0.06), (0.5, 0.04),
    (0.2, 0.02), (0.2, 0.01), (0.2, 0.005),
)
#: Second rule base (xi xi' < 0).
PAPER_RULE_BASE_2 = (
    (2.0, 0.6), (2.0, 0.8), (2.0, 1.0),
    (1.0, 0.1), (1.0, 0.2), (1.0, 0.4),
    (0.5, 0.04), (0.5, 0.06), (0.5, 0.08),
    (0.2, 0.005), (0.2, 0.01), (0.2, 0.02),
)


class UniformSets(NamedTuple):
    """Gaussian sets with evenly spaced centres o_0 + i D and one width, factored:
    ``M_i = exp(k d^2) exp(-2 k i D d) exp(k i^2 D^2)`` with d = chi - o_0 (used when the
    factored exponentials cannot overflow or underflow on the universe).

    The first factor, exp(k d^2), is the same for every set of the input, so the weighted
    average varrho = sum w sigma / sum w (w_ij = M_i(chi_1) M_j(chi_2)) cancels it: the kernel
    computes M_i / exp(k d^2) = r^i exp(k i^2 D^2), r = exp(-2 k D d), one exponential per input
    instead of one per set. (Until 2026-12-23 it computed the factor too, two exponentials per
    input; varrho moved by at most 7 ulp, closer to the exact value: tests/test_fuzzy.py.)"""

    origin: float           #: o_0, the first centre
    k: float                #: -1 / (2 o2^2)
    step_factor: float      #: -2 k D
    scales: tuple           #: exp(k i^2 D^2) for i = 1 .. n_sets - 1


class GaussianSets(NamedTuple):
    """Gaussian sets (13) of any centres and widths."""

    centers: tuple          #: o_1 of each set, in table order
    coefs: tuple            #: -1 / (2 o_2^2) of each set


class FuzzyTable(NamedTuple):
    """The TSFLS as the compiled kernel reads it (built by :meth:`FuzzyGainConfig.table`).

    The class of ``chi1_sets`` / ``chi2_sets`` (:class:`UniformSets` or :class:`GaussianSets`)
    selects how the memberships are computed when numba compiles the kernel (no run-time
    branch in the loops over drones).
    """

    chi1_max: float         #: upper end of chi_1's universe
    chi2_max: float         #: upper end of chi_2's universe
    chi1_sets: NamedTuple   #: AZ, PS, PM, PL of chi_1
    chi2_sets: NamedTuple   #: PS, PM, PL of chi_2
    rules1: tuple           #: rule base 1 flattened in the paper's order: a_1, b_1, a_2, b_2, ...
    rules2: tuple           #: rule base 2, likewise
    mean1: tuple            #: mean (a, b) of rule base 1 (the equal-weight fallback)
    mean2: tuple            #: mean (a, b) of rule base 2


@dataclass(frozen=True)
class FuzzyGainConfig:
    """Memberships and rule bases of the TSFLS.

    Parameters
    ----------
    chi1_centers, chi1_widths : tuple of 4 floats
        o1 and o2 of the Gaussian sets AZ, PS, PM, PL of chi_1 = |xi| (13).
    chi2_centers, chi2_widths : tuple of 3 floats
        o1 and o2 of the sets PS, PM, PL of chi_2 = |xi'|.
    chi1_max, chi2_max : float
        Upper ends of the universes of discourse; the memberships see the inputs clipped
        to them.
    rule_base_1, rule_base_2 : tuple of 12 (a, b) pairs
        Consequents of the paper's two rule bases.
    """

    chi1_centers: tuple = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
    chi1_widths: tuple = (0.15, 0.15, 0.15, 0.15)
    chi2_centers: tuple = (0.0, 2.5, 5.0)
    chi2_widths: tuple = (1.0, 1.0, 1.0)
    chi1_max: float = 1.0
    chi2_max: float = 5.0
    rule_base_1: tuple = field(default=PAPER_RULE_BASE_1)
    rule_base_2: tuple = field(default=PAPER_RULE_BASE_2)

    def __post_init__(self) -> None:
        # every field is stored as floats and tuples of them, whatever sequence or array it came
        # as, so that the record is hashable and compares by value
        def numbers_of(name, shape):
            raw = np.asarray(getattr(self, name))
            if raw.dtype.kind not in "iuf" or raw.shape != shape or not np.all(np.isfinite(raw)):
                return None
            return raw.astype(np.float64)

        for name, n in (("chi1_centers", 4), ("chi1_widths", 4), ("chi2_centers", 3), ("chi2_widths", 3)):
            values = numbers_of(name, (n,))
            if values is None:
                raise ValueError(f"fuzzy {name} needs {n} finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(v) for v in values))
        if min(self.chi1_widths) <= 0 or min(self.chi2_widths) <= 0:
            raise ValueError("fuzzy membership widths must be > 0")
        for name in ("chi1_max", "chi2_max"):
            object.__setattr__(self, name, positive_number(f"fuzzy universe {name}", getattr(self, name)))
        for name in ("rule_base_1", "rule_base_2"):
            base = numbers_of(name, (12, 2))
            if base is None or np.any(base < 0):
                raise ValueError(f"fuzzy {name} needs 12 pairs (a, b) of finite numbers >= 0")
            object.__setattr__(self, name, tuple((float(a), float(b)) for a, b in base))

    def table(self) -> FuzzyTable:
        """The :class:`FuzzyTable` read by :func:`fuzzy_gain_scalar`."""
        def floats(values):
            return tuple(float(v) for v in np.asarray(values, dtype=float).reshape(-1))

        base1 = np.asarray(self.rule_base_1, dtype=float)
        base2 = np.asarray(self.rule_base_2, dtype=float)
        return FuzzyTable(
            chi1_max=float(self.chi1_max), chi2_max=float(self.chi2_max),
            chi1_sets=_sets(self.chi1_centers, self.chi1_widths, self.chi1_max),
            chi2_sets=_sets(self.chi2_centers, self.chi2_widths, self.chi2_max),
            rules1=floats(base1), rules2=floats(base2),
            mean1=floats(base1.mean(axis=0)), mean2=floats(base2.mean(axis=0)))

    def memberships(self, chi, which: int = 1) -> np.ndarray:
        """Membership degrees of the sets of chi_1 (``which=1``: AZ, PS, PM, PL) or
        chi_2 (``which=2``: PS, PM, PL), shape ``chi.shape + (n_sets,)``; for plots."""
        chi = np.asarray(chi, dtype=float)
        centers = np.asarray(self.chi1_centers if which == 1 else self.chi2_centers)
        widths = np.asarray(self.chi1_widths if which == 1 else self.chi2_widths)
        top = self.chi1_max if which == 1 else self.chi2_max
        c = np.clip(chi, 0.0, top)[..., None]
        return np.exp(-((c - centers) ** 2) / (2.0 * widths ** 2))


def _sets(centers, widths, top):
    """:class:`UniformSets` for evenly spaced sets of one width whose factored exponentials
    cannot overflow on [0, top]; :class:`GaussianSets` otherwise."""
    c = np.asarray(centers, dtype=float)
    w = np.asarray(widths, dtype=float)
    step = c[1] - c[0]
    k = -0.5 / w[0] ** 2
    d_max = max(abs(0.0 - c[0]), abs(top - c[0]))
    uniform = bool(np.allclose(np.diff(c), step, rtol=1e-12, atol=1e-15) and np.all(w == w[0]) and step > 0
                   and abs(k) * d_max ** 2 < 600.0 and 2.0 * abs(k) * (c.size - 1) * step * d_max < 600.0)
    if not uniform:
        return GaussianSets(tuple(float(v) for v in c), tuple(float(v) for v in -0.5 / w ** 2))
    scales = tuple(float(v) for v in np.exp(k * (np.arange(1, c.size) * step) ** 2))
    return UniformSets(float(c[0]), float(k), float(-2.0 * k * step), scales)


kernel = numba.njit(cache=True, nogil=True, error_model="numpy")


@kernel
def _gauss(x, center, coefficient):
    d = x - center
    return fast_exp(coefficient * d * d)


@kernel
def _rule_row(m2_pl, m2_pm, m2_ps, rules1, rules2, first, q):
    """Sums over chi_2's sets of one chi_1 row of the rule base in force (``first``: rule
    base 1): (sum_j m2_j a_ij, sum_j m2_j b_ij)."""
    a = (m2_pl * (rules1[q] if first else rules2[q]) + m2_pm * (rules1[q + 2] if first else rules2[q + 2])
         + m2_ps * (rules1[q + 4] if first else rules2[q + 4]))
    b = (m2_pl * (rules1[q + 1] if first else rules2[q + 1]) + m2_pm * (rules1[q + 3] if first else rules2[q + 3])
         + m2_ps * (rules1[q + 5] if first else rules2[q + 5]))
    return a, b


@kernel
def _rule_sums(m1_pl, m1_pm, m1_ps, m1_az, m2_pl, m2_pm, m2_ps, rules1, rules2, first):
    """sum_ij M_i M_j a_ij and sum_ij M_i M_j b_ij over the twelve rules of the base in force
    (its consequents picked per lane before the sums: one sum, not one per base)."""
    # rows in the paper's order: chi_1 = PL (rules 1-3), PM (4-6), PS (7-9), AZ (10-12)
    a_pl, b_pl = _rule_row(m2_pl, m2_pm, m2_ps, rules1, rules2, first, 0)
    a_pm, b_pm = _rule_row(m2_pl, m2_pm, m2_ps, rules1, rules2, first, 6)
    a_ps, b_ps = _rule_row(m2_pl, m2_pm, m2_ps, rules1, rules2, first, 12)
    a_az, b_az = _rule_row(m2_pl, m2_pm, m2_ps, rules1, rules2, first, 18)
    return (m1_pl * a_pl + m1_pm * a_pm + m1_ps * a_ps + m1_az * a_az,
            m1_pl * b_pl + m1_pm * b_pm + m1_ps * b_ps + m1_az * b_az)


def memberships(sets, c):
    """Membership degrees of the clipped input c in ``sets`` (in table order), by the sets' class,
    up to a positive factor common to all of them (which the weighted average (wtaver) cancels):
    for :class:`UniformSets` the first set's Gaussian exp(k d^2) is left out, so their degrees
    cost one exponential (``exp(-2 k D d)``, whose powers times the constant scales give the
    ratios M_i / M_0); :class:`GaussianSets` give the degrees themselves."""


@overload(memberships, jit_options={"cache": True, "nogil": True, "error_model": "numpy"})
def _memberships(sets, c):
    cls = getattr(sets, "instance_class", None)
    if cls is UniformSets and len(sets.types[3]) == 3:
        def uniform4(sets, c):
            r = fast_exp(sets.step_factor * (c - sets.origin))
            r2 = r * r
            return 1.0, r * sets.scales[0], r2 * sets.scales[1], r2 * r * sets.scales[2]
        return uniform4
    if cls is UniformSets and len(sets.types[3]) == 2:
        def uniform3(sets, c):
            r = fast_exp(sets.step_factor * (c - sets.origin))
            return 1.0, r * sets.scales[0], r * r * sets.scales[1]
        return uniform3
    if cls is GaussianSets and len(sets.types[0]) == 4:
        def gauss4(sets, c):
            return (_gauss(c, sets.centers[0], sets.coefs[0]), _gauss(c, sets.centers[1], sets.coefs[1]),
                    _gauss(c, sets.centers[2], sets.coefs[2]), _gauss(c, sets.centers[3], sets.coefs[3]))
        return gauss4
    if cls is GaussianSets and len(sets.types[0]) == 3:
        def gauss3(sets, c):
            return (_gauss(c, sets.centers[0], sets.coefs[0]), _gauss(c, sets.centers[1], sets.coefs[1]),
                    _gauss(c, sets.centers[2], sets.coefs[2]))
        return gauss3
    raise numba.core.errors.TypingError(f"not a set of fuzzy memberships: {sets}")


@kernel
def fuzzy_gain_scalar(xi, xi_dot, table):
    """varrho(chi_1 = |xi|, chi_2 = |xi'|) of the TSFLS, for one channel (``table``: FuzzyTable).

    The product weights w_ij = M_i(chi_1) M_j(chi_2) make the wtaver denominator separable,
    sum_ij w_ij = (sum_i M_i)(sum_j M_j). The memberships may carry a factor common to the
    sets of their input (:func:`memberships`), which the ratio cancels. Written without
    data-dependent branches (the consequents of the rule base in force are selected per lane,
    then summed once) so that a loop over drones vectorises.
    """
    chi1 = abs(xi)
    chi2 = abs(xi_dot)
    m1_az, m1_ps, m1_pm, m1_pl = memberships(table.chi1_sets, min(chi1, table.chi1_max))
    m2_ps, m2_pm, m2_pl = memberships(table.chi2_sets, min(chi2, table.chi2_max))
    first = xi * xi_dot >= 0.0
    num_a, num_b = _rule_sums(m1_pl, m1_pm, m1_ps, m1_az, m2_pl, m2_pm, m2_ps, table.rules1, table.rules2, first)
    den = (m1_pl + m1_pm + m1_ps + m1_az) * (m2_pl + m2_pm + m2_ps)
    # every weight underflowed (memberships too narrow for the input): equal weights (only
    # GaussianSets can: the first degree of UniformSets is 1)
    fallback = den < 1e-300
    mean_a = table.mean1[0] if first else table.mean2[0]
    mean_b = table.mean1[1] if first else table.mean2[1]
    num_a = mean_a if fallback else num_a
    num_b = mean_b if fallback else num_b
    den = 1.0 if fallback else den
    return (num_a * chi1 + num_b * chi2) / den


@numba.njit(cache=True, error_model="numpy")
def _map_fuzzy(xi, xi_dot, table, out):
    for i in range(xi.size):
        out[i] = fuzzy_gain_scalar(xi[i], xi_dot[i], table)


def fuzzy_gain(xi, xi_dot, config: FuzzyGainConfig | None = None) -> np.ndarray:
    """The fuzzy adaptive parameter varrho, elementwise over broadcast ``xi`` and ``xi_dot``."""
    x, xd = np.broadcast_arrays(np.asarray(xi, dtype=np.float64), np.asarray(xi_dot, dtype=np.float64))
    shape = x.shape
    x = np.ascontiguousarray(x).reshape(-1)
    xd = np.ascontiguousarray(xd).reshape(-1)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xd))):
        raise ValueError("fuzzy_gain needs finite inputs")
    out = np.empty_like(x)
    _map_fuzzy(x, xd, (config or FuzzyGainConfig()).table(), out)
    return out.reshape(shape)
