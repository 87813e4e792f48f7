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
  chi_1's four sets evenly on [0, 1] (centers 0, 1/3, 2/3, 1, width 0.15) and chi_2's
  three evenly on [0, 5] (centers 0, 2.5, 5, width 1), the ranges |s| and |s'| take in
  the paper's experiments; they are fields of :class:`FuzzyGainConfig`. Evenly spaced
  sets of one width are computed with two exponentials per input (exactly the same
  Gaussians, factored); other layouts take the general path.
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

from controllers.vecmath import fast_exp

# Layout of the packed table used by the compiled kernel.
FZ_CHI1_CENTERS = 0   # AZ, PS, PM, PL
FZ_CHI1_WIDTHS = 4
FZ_CHI2_CENTERS = 8   # PS, PM, PL
FZ_CHI2_WIDTHS = 11
FZ_CHI1_MAX = 14
FZ_CHI2_MAX = 15
FZ_BASE1 = 16         # 12 rules x (a, b)
FZ_BASE2 = 40
FZ_CHI1_COEF = 64     # -1 / (2 o2^2) of each chi_1 set (precomputed)
FZ_CHI2_COEF = 68     # -1 / (2 o2^2) of each chi_2 set
# Fast path for equally spaced centers with one common width (the defaults): with
# d = chi - o_0, M_i = exp(k d^2) * exp(-2 k i D d) * exp(k i^2 D^2), two exponentials per
# input instead of one per set. Entries: flag, o_0, k, -2 k D, then exp(k i^2 D^2), i >= 1.
FZ_UNIFORM1 = 71      # flag, o_0, k, -2kD, K1, K2, K3
FZ_UNIFORM2 = 78      # flag, o_0, k, -2kD, K1, K2
FZ_MEAN1 = 84         # mean (a, b) of rule base 1 (the equal-weight fallback)
FZ_MEAN2 = 86         # mean (a, b) of rule base 2
FZ_SIZE = 88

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

    chi1_centers: tuple = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
    chi1_widths: tuple = (0.15, 0.15, 0.15, 0.15)
    chi2_centers: tuple = (0.0, 2.5, 5.0)
    chi2_widths: tuple = (1.0, 1.0, 1.0)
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
        t[FZ_CHI1_COEF:FZ_CHI1_COEF + 4] = -0.5 / np.asarray(self.chi1_widths, dtype=float) ** 2
        t[FZ_CHI2_COEF:FZ_CHI2_COEF + 3] = -0.5 / np.asarray(self.chi2_widths, dtype=float) ** 2
        t[FZ_UNIFORM1:FZ_UNIFORM1 + 7] = _uniform_entries(self.chi1_centers, self.chi1_widths, self.chi1_max)
        t[FZ_UNIFORM2:FZ_UNIFORM2 + 6] = _uniform_entries(self.chi2_centers, self.chi2_widths, self.chi2_max)
        t[FZ_MEAN1:FZ_MEAN1 + 2] = np.mean(np.asarray(self.rule_base_1, dtype=float), axis=0)
        t[FZ_MEAN2:FZ_MEAN2 + 2] = np.mean(np.asarray(self.rule_base_2, dtype=float), axis=0)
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


def _uniform_entries(centers, widths, top) -> np.ndarray:
    """Table entries of the fast path (flag 0 where the sets are not uniform, or where the
    factored exponentials could overflow on the universe [0, top])."""
    c = np.asarray(centers, dtype=float)
    w = np.asarray(widths, dtype=float)
    out = np.zeros(4 + c.size - 1)
    step = c[1] - c[0]
    k = -0.5 / w[0] ** 2
    d_max = max(abs(0.0 - c[0]), abs(top - c[0]))
    uniform = (np.allclose(np.diff(c), step, rtol=1e-12, atol=1e-15) and np.all(w == w[0]) and step > 0
               and abs(k) * d_max ** 2 < 600.0 and 2.0 * abs(k) * (c.size - 1) * step * d_max < 600.0)
    if uniform:
        out[0] = 1.0
        out[1] = c[0]
        out[2] = k
        out[3] = -2.0 * k * step
        out[4:] = np.exp(k * (np.arange(1, c.size) * step) ** 2)
    return out


kernel = numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")


@kernel
def _gauss(x, center, coefficient):
    d = x - center
    return fast_exp(coefficient * d * d)


@kernel
def _rule_row(m2_pl, m2_pm, m2_ps, table, q):
    """Sums over chi_2's sets of one chi_1 row: (sum_j m2_j a_ij, sum_j m2_j b_ij)."""
    a = m2_pl * table[q] + m2_pm * table[q + 2] + m2_ps * table[q + 4]
    b = m2_pl * table[q + 1] + m2_pm * table[q + 3] + m2_ps * table[q + 5]
    return a, b


@kernel
def _rule_sums(m1_pl, m1_pm, m1_ps, m1_az, m2_pl, m2_pm, m2_ps, table, base):
    """sum_ij M_i M_j a_ij and sum_ij M_i M_j b_ij over the twelve rules of one base."""
    # rows in the paper's order: chi_1 = PL (rules 1-3), PM (4-6), PS (7-9), AZ (10-12)
    a_pl, b_pl = _rule_row(m2_pl, m2_pm, m2_ps, table, base)
    a_pm, b_pm = _rule_row(m2_pl, m2_pm, m2_ps, table, base + 6)
    a_ps, b_ps = _rule_row(m2_pl, m2_pm, m2_ps, table, base + 12)
    a_az, b_az = _rule_row(m2_pl, m2_pm, m2_ps, table, base + 18)
    return (m1_pl * a_pl + m1_pm * a_pm + m1_ps * a_ps + m1_az * a_az,
            m1_pl * b_pl + m1_pm * b_pm + m1_ps * b_ps + m1_az * b_az)


@kernel
def fuzzy_gain_scalar(xi, xi_dot, table):
    """varrho(chi_1 = |xi|, chi_2 = |xi'|) of the TSFLS, for one channel.

    The product weights w_ij = M_i(chi_1) M_j(chi_2) make the wtaver denominator separable,
    sum_ij w_ij = (sum_i M_i)(sum_j M_j). Written without data-dependent branches (both
    rule bases are summed, then selected) so that a loop over drones vectorises.
    """
    chi1 = abs(xi)
    chi2 = abs(xi_dot)
    c1 = min(chi1, table[FZ_CHI1_MAX])
    c2 = min(chi2, table[FZ_CHI2_MAX])
    if table[FZ_UNIFORM1] > 0.5:
        d = c1 - table[FZ_UNIFORM1 + 1]
        m1_az = fast_exp(table[FZ_UNIFORM1 + 2] * d * d)
        r = fast_exp(table[FZ_UNIFORM1 + 3] * d)
        m1_ps = m1_az * r * table[FZ_UNIFORM1 + 4]
        m1_pm = m1_az * r * r * table[FZ_UNIFORM1 + 5]
        m1_pl = m1_az * r * r * r * table[FZ_UNIFORM1 + 6]
    else:
        m1_az = _gauss(c1, table[FZ_CHI1_CENTERS + 0], table[FZ_CHI1_COEF + 0])
        m1_ps = _gauss(c1, table[FZ_CHI1_CENTERS + 1], table[FZ_CHI1_COEF + 1])
        m1_pm = _gauss(c1, table[FZ_CHI1_CENTERS + 2], table[FZ_CHI1_COEF + 2])
        m1_pl = _gauss(c1, table[FZ_CHI1_CENTERS + 3], table[FZ_CHI1_COEF + 3])
    if table[FZ_UNIFORM2] > 0.5:
        d = c2 - table[FZ_UNIFORM2 + 1]
        m2_ps = fast_exp(table[FZ_UNIFORM2 + 2] * d * d)
        r = fast_exp(table[FZ_UNIFORM2 + 3] * d)
        m2_pm = m2_ps * r * table[FZ_UNIFORM2 + 4]
        m2_pl = m2_ps * r * r * table[FZ_UNIFORM2 + 5]
    else:
        m2_ps = _gauss(c2, table[FZ_CHI2_CENTERS + 0], table[FZ_CHI2_COEF + 0])
        m2_pm = _gauss(c2, table[FZ_CHI2_CENTERS + 1], table[FZ_CHI2_COEF + 1])
        m2_pl = _gauss(c2, table[FZ_CHI2_CENTERS + 2], table[FZ_CHI2_COEF + 2])
    a1, b1 = _rule_sums(m1_pl, m1_pm, m1_ps, m1_az, m2_pl, m2_pm, m2_ps, table, FZ_BASE1)
    a2, b2 = _rule_sums(m1_pl, m1_pm, m1_ps, m1_az, m2_pl, m2_pm, m2_ps, table, FZ_BASE2)
    first = xi * xi_dot >= 0.0
    num_a = a1 if first else a2
    num_b = b1 if first else b2
    den = (m1_pl + m1_pm + m1_ps + m1_az) * (m2_pl + m2_pm + m2_ps)
    # every weight underflowed (memberships too narrow for the input): equal weights
    fallback = den < 1e-300
    mean_a = table[FZ_MEAN1] if first else table[FZ_MEAN2]
    mean_b = table[FZ_MEAN1 + 1] if first else table[FZ_MEAN2 + 1]
    num_a = mean_a if fallback else num_a
    num_b = mean_b if fallback else num_b
    den = 1.0 if fallback else den
    return (num_a * chi1 + num_b * chi2) / den


@kernel
def _memberships_lanes(chi, top, table, centers, coefs, uniform, n_sets, m):
    """Membership degrees of clipped |chi| for each lane b: m[i, b], sets in table order."""
    n = chi.shape[0]
    if table[uniform] > 0.5:
        o0 = table[uniform + 1]
        k = table[uniform + 2]
        kd = table[uniform + 3]
        k1 = table[uniform + 4]
        k2 = table[uniform + 5]
        k3 = table[uniform + 6] if n_sets == 4 else 0.0
        for b in range(n):
            d = min(abs(chi[b]), top) - o0
            first = fast_exp(k * d * d)
            r = fast_exp(kd * d)
            m[0, b] = first
            m[1, b] = first * r * k1
            m[2, b] = first * r * r * k2
            if n_sets == 4:
                m[3, b] = first * r * r * r * k3
    else:
        for i in range(n_sets):
            center = table[centers + i]
            coef = table[coefs + i]
            for b in range(n):
                m[i, b] = _gauss(min(abs(chi[b]), top), center, coef)


@kernel
def fuzzy_gain_lanes(xi, xi_dot, table, out, m1, m2, acc):
    """:func:`fuzzy_gain_scalar` for every lane b of ``xi``, ``xi_dot`` (B,) into ``out`` (B,).

    The same operations in the same order as the scalar version (identical numbers), laid
    out as loops over the lanes with the table entries loaded outside them, so that the
    compiler vectorises them. Scratch: m1 (4, B), m2 (3, B), acc (4, B).
    """
    n = xi.shape[0]
    _memberships_lanes(xi, table[FZ_CHI1_MAX], table, FZ_CHI1_CENTERS, FZ_CHI1_COEF, FZ_UNIFORM1, 4, m1)
    _memberships_lanes(xi_dot, table[FZ_CHI2_MAX], table, FZ_CHI2_CENTERS, FZ_CHI2_COEF, FZ_UNIFORM2, 3, m2)
    # acc rows: (sum a, sum b) of rule base 1, then of rule base 2; chi_1 rows PL, PM, PS, AZ
    for r in range(4):
        base = FZ_BASE1 if r < 2 else FZ_BASE2
        col = r % 2
        row = acc[r]
        for b in range(n):
            row[b] = 0.0
        for i in range(4):
            q = base + 6 * i + col
            c_pl = table[q]
            c_pm = table[q + 2]
            c_ps = table[q + 4]
            mi = m1[3 - i]
            for b in range(n):
                row[b] = row[b] + mi[b] * (m2[2, b] * c_pl + m2[1, b] * c_pm + m2[0, b] * c_ps)
    mean_a1 = table[FZ_MEAN1]
    mean_b1 = table[FZ_MEAN1 + 1]
    mean_a2 = table[FZ_MEAN2]
    mean_b2 = table[FZ_MEAN2 + 1]
    for b in range(n):
        chi1 = abs(xi[b])
        chi2 = abs(xi_dot[b])
        first = xi[b] * xi_dot[b] >= 0.0
        num_a = acc[0, b] if first else acc[2, b]
        num_b = acc[1, b] if first else acc[3, b]
        den = (m1[3, b] + m1[2, b] + m1[1, b] + m1[0, b]) * (m2[2, b] + m2[1, b] + m2[0, b])
        fallback = den < 1e-300
        mean_a = mean_a1 if first else mean_a2
        mean_b = mean_b1 if first else mean_b2
        num_a = mean_a if fallback else num_a
        num_b = mean_b if fallback else num_b
        den = 1.0 if fallback else den
        out[b] = (num_a * chi1 + num_b * chi2) / den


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
    _map_fuzzy(x, xd, (config or FuzzyGainConfig()).as_array(), out)
    return out.reshape(shape)
