"""Takagi-Sugeno fuzzy logic system (TSFLS) of Section III-C: the fuzzy adaptive gain varrho.

Inputs chi_1 = |xi| and chi_2 = |xi'|. Fuzzification with Gaussian memberships (13),
``M(chi) = exp(-(chi - o1)^2 / (2 o2^2))``: four sets AZ, PS, PM, PL for chi_1 and three
sets PS, PM, PL for chi_2. Twelve rules "if chi_1 is A and chi_2 is B then
sigma = a chi_1 + b chi_2", two rule bases (the first where xi xi' >= 0, the second
otherwise), weighted-average ("wtaver") defuzzification
``varrho = sum_q w_q sigma_q / sum_q w_q`` with ``w_q = M_q(chi_1) M_q(chi_2)``.

Open points decided here (see NOTES.md)
---------------------------------------
* The membership parameters (o1, o2) are drawn in Fig. 2 only. The defaults below place
  chi_1's sets on [0, 1] and chi_2's on [0, 5], the ranges |s| and |s'| take in the
  paper's experiments; they are fields of :class:`FuzzyGainConfig`.
* For inputs beyond the universe every Gaussian weight underflows (0/0). The memberships
  are evaluated on the inputs clipped to the universe ``[0, chi1_max]``,
  ``[0, chi2_max]``; the rule consequents use the raw inputs, so varrho keeps growing
  with |xi| and stays finite and >= 0 for any finite input. Should all weights still be
  zero (a user's too narrow memberships), the rules are averaged with equal weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

# Layout of the packed table used by the compiled kernel.
FZ_CHI1_CENTERS = 0   # AZ, PS, PM, PL
FZ_CHI1_WIDTHS = 4
FZ_CHI2_CENTERS = 8   # PS, PM, PL
FZ_CHI2_WIDTHS = 11
FZ_CHI1_MAX = 14
FZ_CHI2_MAX = 15
FZ_BASE1 = 16         # 12 rules x (a, b)
FZ_BASE2 = 40
FZ_SIZE = 64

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

    chi1_centers: tuple = (0.0, 0.2, 0.5, 1.0)
    chi1_widths: tuple = (0.05, 0.1, 0.15, 0.25)
    chi2_centers: tuple = (0.0, 2.5, 5.0)
    chi2_widths: tuple = (1.0, 1.0, 1.5)
    chi1_max: float = 1.0
    chi2_max: float = 5.0
    rule_base_1: tuple = field(default=PAPER_RULE_BASE_1)
    rule_base_2: tuple = field(default=PAPER_RULE_BASE_2)

    def __post_init__(self) -> None:
        for name, n in (("chi1_centers", 4), ("chi1_widths", 4), ("chi2_centers", 3), ("chi2_widths", 3)):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != (n,) or not np.all(np.isfinite(values)):
                raise ValueError(f"fuzzy {name} needs {n} finite numbers, got {getattr(self, name)!r}")
        if np.any(np.asarray(self.chi1_widths) <= 0) or np.any(np.asarray(self.chi2_widths) <= 0):
            raise ValueError("fuzzy membership widths must be > 0")
        if not (self.chi1_max > 0 and self.chi2_max > 0):
            raise ValueError("fuzzy universes chi1_max and chi2_max must be > 0")
        for name in ("rule_base_1", "rule_base_2"):
            base = np.asarray(getattr(self, name), dtype=float)
            if base.shape != (12, 2) or not np.all(np.isfinite(base)) or np.any(base < 0):
                raise ValueError(f"fuzzy {name} needs 12 pairs (a, b) of finite numbers >= 0")

    def as_array(self) -> np.ndarray:
        """Packed float64 table read by :func:`fuzzy_gain_scalar`."""
        t = np.empty(FZ_SIZE)
        t[FZ_CHI1_CENTERS:FZ_CHI1_CENTERS + 4] = self.chi1_centers
        t[FZ_CHI1_WIDTHS:FZ_CHI1_WIDTHS + 4] = self.chi1_widths
        t[FZ_CHI2_CENTERS:FZ_CHI2_CENTERS + 3] = self.chi2_centers
        t[FZ_CHI2_WIDTHS:FZ_CHI2_WIDTHS + 3] = self.chi2_widths
        t[FZ_CHI1_MAX] = self.chi1_max
        t[FZ_CHI2_MAX] = self.chi2_max
        t[FZ_BASE1:FZ_BASE1 + 24] = np.asarray(self.rule_base_1, dtype=float).reshape(-1)
        t[FZ_BASE2:FZ_BASE2 + 24] = np.asarray(self.rule_base_2, dtype=float).reshape(-1)
        return t

    def memberships(self, chi, which: int = 1) -> np.ndarray:
        """Membership degrees of the sets of chi_1 (``which=1``: AZ, PS, PM, PL) or
        chi_2 (``which=2``: PS, PM, PL), shape ``chi.shape + (n_sets,)``; for plots."""
        chi = np.asarray(chi, dtype=float)
        centers = np.asarray(self.chi1_centers if which == 1 else self.chi2_centers)
        widths = np.asarray(self.chi1_widths if which == 1 else self.chi2_widths)
        top = self.chi1_max if which == 1 else self.chi2_max
        c = np.clip(chi, 0.0, top)[..., None]
        return np.exp(-((c - centers) ** 2) / (2.0 * widths ** 2))


@numba.njit(cache=True, nogil=True)
def _gauss(x, center, width):
    d = x - center
    return np.exp(-d * d / (2.0 * width * width))


@numba.njit(cache=True, nogil=True)
def fuzzy_gain_scalar(xi, xi_dot, table):
    """varrho(chi_1 = |xi|, chi_2 = |xi'|) of the TSFLS, for one channel."""
    chi1 = abs(xi)
    chi2 = abs(xi_dot)
    c1 = min(chi1, table[FZ_CHI1_MAX])
    c2 = min(chi2, table[FZ_CHI2_MAX])
    # chi_1 sets indexed from PL (0) down to AZ (3) to match the rule order.
    m1 = (_gauss(c1, table[FZ_CHI1_CENTERS + 3], table[FZ_CHI1_WIDTHS + 3]),
          _gauss(c1, table[FZ_CHI1_CENTERS + 2], table[FZ_CHI1_WIDTHS + 2]),
          _gauss(c1, table[FZ_CHI1_CENTERS + 1], table[FZ_CHI1_WIDTHS + 1]),
          _gauss(c1, table[FZ_CHI1_CENTERS + 0], table[FZ_CHI1_WIDTHS + 0]))
    # chi_2 sets indexed PL (0), PM (1), PS (2).
    m2 = (_gauss(c2, table[FZ_CHI2_CENTERS + 2], table[FZ_CHI2_WIDTHS + 2]),
          _gauss(c2, table[FZ_CHI2_CENTERS + 1], table[FZ_CHI2_WIDTHS + 1]),
          _gauss(c2, table[FZ_CHI2_CENTERS + 0], table[FZ_CHI2_WIDTHS + 0]))
    base = FZ_BASE1 if xi * xi_dot >= 0.0 else FZ_BASE2
    den = 0.0
    num_a = 0.0
    num_b = 0.0
    for i in range(4):
        for j in range(3):
            w = m1[i] * m2[j]
            q = base + 2 * (3 * i + j)
            den += w
            num_a += w * table[q]
            num_b += w * table[q + 1]
    if den < 1e-300:
        den = 12.0
        num_a = 0.0
        num_b = 0.0
        for q in range(12):
            num_a += table[base + 2 * q]
            num_b += table[base + 2 * q + 1]
    return (num_a * chi1 + num_b * chi2) / den


@numba.njit(cache=True)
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
    _map_fuzzy(x, xd, (config or FuzzyGainConfig()).as_array(), out)
    return out.reshape(shape)
