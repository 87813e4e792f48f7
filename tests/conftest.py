"""Shared test set-up and independent numpy implementations of the paper's formulas.

The functions below re-implement, straight from the paper's equations and without
importing the package's kernels, what the compiled code computes: the activation
functions (10)-(12) and p3 of (39), the TSFLS weighted average of Section III-C, Q and G
of (5), and the three control laws. Tests compare the package against them, so a wrong
sign or index in either shows up as a mismatch. The open points of docs/PAPER_NOTES.md are read as
the package documents them (fuzzy memberships on clipped inputs, forward-Euler integral
state, backward-difference chi_2, Omega_bar of the previous command).
"""

from __future__ import annotations

import math
import os

import matplotlib
import numpy as np
import pytest
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")

# The first call of a numba kernel compiles it (or loads the cache): no per-example deadline.
settings.register_profile("quadtrack", deadline=None, max_examples=100,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", deadline=None, max_examples=200, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "quadtrack"))


@pytest.fixture(autouse=True)
def _compile_notice_already_given(monkeypatch):
    """Every test starts as if this process had given its one compile notice (the CLI's first-run
    line or the environments' compile line, quad_env._numba_cache.notice). Otherwise the notice
    lands in the stderr of whichever test compiles first: which test that is depends on the order
    the tests run in and on what the cache holds, and the command tests that count stderr's lines
    (a refusal is one line) failed when run alone on an empty cache. tests/test_numba_cache.py
    tests the notice itself and resets this."""
    from quad_env import _numba_cache

    monkeypatch.setattr(_numba_cache, "_NOTICE_GIVEN", {"given": True})


# --------------------------------------------------------------------------------------
# Activation functions
# --------------------------------------------------------------------------------------
def np_lambda(alpha, beta):
    """lambda below (10)."""
    return math.pi / math.sin((1 - beta) * math.pi / (alpha - beta)) / (alpha - beta)


def np_rho(xi, mu):
    """(11) with arccsc(y) = arcsin(1/y)."""
    a = np.abs(np.asarray(xi, dtype=float))
    with np.errstate(divide="ignore", over="ignore"):
        y = 1.0 / a + 1.0  # inf at xi = 0 -> arcsin(0) = 0
    return np.exp(mu * np.arcsin(1.0 / y))


def np_p1(xi, gain, tp, alpha, beta, mu):
    """(10): 4 lam / T_p (|xi|^a + |xi|^b) sign + varrho sign + rho xi."""
    xi = np.asarray(xi, dtype=float)
    lam = np_lambda(alpha, beta)
    a = np.abs(xi)
    return (4 * lam / tp * (a ** alpha + a ** beta) * np.sign(xi) + gain * np.sign(xi)
            + np_rho(xi, mu) * xi)


def np_p2(xi, tp, alpha, beta, eps1, slope=False):
    """(12) and its derivative."""
    xi = np.asarray(xi, dtype=float)
    lam = np_lambda(alpha, beta)
    k = 2 * lam / tp
    i1 = (2 - alpha) * eps1 ** (alpha - 1) + (2 - beta) * eps1 ** (beta - 1)
    i2 = (alpha - 1) * eps1 ** (alpha - 2) + (beta - 1) * eps1 ** (beta - 2)
    a = np.abs(xi)
    outer = a > eps1
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if slope:
            return np.where(outer, k * (alpha * a ** (alpha - 1) + beta * a ** (beta - 1)),
                            k * (i1 + 2 * i2 * a))
        return np.where(outer, k * (a ** alpha + a ** beta) * np.sign(xi),
                        k * (i1 * xi + i2 * xi ** 2 * np.sign(xi)))


def np_p3(e, c1, c2, eps2, slope=False):
    """p3 of (39) with the coefficients read by analogy with iota_1, iota_2 (docs/PAPER_NOTES.md)."""
    e = np.asarray(e, dtype=float)
    r = c1 / c2
    l1 = (2 - r) * eps2 ** (r - 1)
    l2 = (r - 1) * eps2 ** (r - 2)
    a = np.abs(e)
    outer = a > eps2
    with np.errstate(divide="ignore", invalid="ignore"):
        if slope:
            return np.where(outer, r * a ** (r - 1), l1 + 2 * l2 * a)
        return np.where(outer, a ** r * np.sign(e), l1 * e + l2 * e ** 2 * np.sign(e))


# --------------------------------------------------------------------------------------
# TSFLS (Section III-C)
# --------------------------------------------------------------------------------------
# Rule q of the paper: (set of chi_1, set of chi_2).
RULES = [("PL", "PL"), ("PL", "PM"), ("PL", "PS"), ("PM", "PL"), ("PM", "PM"), ("PM", "PS"),
         ("PS", "PL"), ("PS", "PM"), ("PS", "PS"), ("AZ", "PL"), ("AZ", "PM"), ("AZ", "PS")]
BASE_1 = [(2, 1), (2, 0.8), (2, 0.6), (1, 0.4), (1, 0.2), (1, 0.1), (0.5, 0.08), (0.5, 0.06),
          (0.5, 0.04), (0.2, 0.02), (0.2, 0.01), (0.2, 0.005)]
BASE_2 = [(2, 0.6), (2, 0.8), (2, 1), (1, 0.1), (1, 0.2), (1, 0.4), (0.5, 0.04), (0.5, 0.06),
          (0.5, 0.08), (0.2, 0.005), (0.2, 0.01), (0.2, 0.02)]


def gauss(chi, o1, o2):
    """(13)."""
    return math.exp(-((chi - o1) ** 2) / (2 * o2 ** 2))


def memberships(config, chi1, chi2):
    """Degrees of the sets of chi_1 (AZ, PS, PM, PL) and chi_2 (PS, PM, PL), on clipped inputs."""
    c1 = min(max(chi1, 0.0), config.chi1_max)
    c2 = min(max(chi2, 0.0), config.chi2_max)
    m1 = {name: gauss(c1, o1, o2) for name, o1, o2 in
          zip(("AZ", "PS", "PM", "PL"), config.chi1_centers, config.chi1_widths)}
    m2 = {name: gauss(c2, o1, o2) for name, o1, o2 in
          zip(("PS", "PM", "PL"), config.chi2_centers, config.chi2_widths)}
    return m1, m2


def np_fuzzy_gain(xi, xi_dot, config, base=None):
    """varrho = sum_q w_q sigma_q / sum_q w_q, w_q = M_q(chi_1) M_q(chi_2), sigma_q = a chi_1 + b chi_2.

    ``base`` forces rule base 1 or 2; by default the paper's choice (1 if xi xi' >= 0).
    """
    chi1, chi2 = abs(xi), abs(xi_dot)
    if base is None:
        base = 1 if xi * xi_dot >= 0 else 2
    table = config.rule_base_1 if base == 1 else config.rule_base_2
    m1, m2 = memberships(config, chi1, chi2)
    weights = [m1[a] * m2[b] for a, b in RULES]
    if sum(weights) < 1e-300:
        weights = [1.0] * 12
    sigma = [a * chi1 + b * chi2 for a, b in table]
    return sum(w * s for w, s in zip(weights, sigma)) / sum(weights)


# --------------------------------------------------------------------------------------
# Model (5)
# --------------------------------------------------------------------------------------
def np_Q(velocity, omega_bar, p):
    """Q(Gamma_2) of (5), 5th row divided by J_y (corrected) or J_x (printed_pitch_row)."""
    dx, dy, dz, dphi, dtheta, dpsi = velocity
    m, jx, jy, jz, jr = p.mass, p.inertia_x, p.inertia_y, p.inertia_z, p.rotor_inertia
    pitch_div = jx if p.printed_pitch_row else jy
    return np.array([
        -p.drag_x * dx / m,
        -p.drag_y * dy / m,
        -p.drag_z * dz / m - p.gravity,
        (jy - jz) * dtheta * dpsi / jx - jr * omega_bar * dtheta / jx - p.friction_x * dphi / jx,
        (jz - jx) * dphi * dpsi / pitch_div + jr * omega_bar * dphi / pitch_div - p.friction_y * dtheta / jy,
        (jx - jy) * dphi * dtheta / jz - p.friction_z * dpsi / jz,
    ])


def np_G(attitude, p):
    """Diagonal of G(Gamma_1) of (5)."""
    phi, theta = attitude[3], attitude[4]
    m = p.mass
    return np.array([1 / m, 1 / m, math.cos(phi) * math.cos(theta) / m,
                     1 / p.inertia_x, 1 / p.inertia_y, 1 / p.inertia_z])


def np_mixer(p):
    """M of (4)."""
    kl, arm, z = p.lift_coefficient, p.arm_length, p.reverse_moment
    b = math.sqrt(2) / 2 * arm * kl
    return np.array([[kl, kl, kl, kl], [b, b, -b, -b], [-b, b, b, -b], [-z, z, -z, z]])


def np_omega_bar(u, p):
    """Omega_bar = w1 - w2 + w3 - w4, w^2 = M^-1 [u3..u6] clipped at 0 (documented choice)."""
    w2 = np.linalg.solve(np_mixer(p), np.asarray(u, dtype=float)[2:6])
    w = np.sqrt(np.maximum(w2, 0.0))
    return w[0] - w[1] + w[2] - w[3]


# --------------------------------------------------------------------------------------
# Control laws
# --------------------------------------------------------------------------------------
class NumpyARPTNSMC:
    """(15), (17), (18) for one drone, step by step, as documented in controllers/arptnsmc.py."""

    def __init__(self, p, tp=2.0, alpha=2.0, beta=0.2, mu=16 / math.pi, eps1=0.01, config=None,
                 c3=None, derivative="designed"):
        from controllers.fuzzy import FuzzyGainConfig

        self.p, self.tp, self.alpha, self.beta, self.mu, self.eps1 = p, tp, alpha, beta, mu, eps1
        self.config = config or FuzzyGainConfig()
        self.c3, self.derivative = c3, derivative
        self.integral = np.zeros(6)
        self.prev_s = self.prev_v = None
        self.omega_bar = 0.0

    def __call__(self, x, ref, dt):
        a = (self.tp, self.alpha, self.beta)
        e = x[:6] - ref[:6]
        de = x[6:] - ref[6:12]
        s = de + np_p2(e, *a, self.eps1)
        v = s + self.integral
        if self.c3 is not None:
            gain_s = gain_v = np.full(6, float(self.c3))
        else:
            if self.derivative == "designed":
                p1v0 = np_p1(v, 0.0, *a, self.mu)
                ds = -np_p1(s, 0.0, *a, self.mu) - p1v0
                dv = -p1v0
            elif self.prev_s is None:
                ds = dv = np.zeros(6)
            else:
                ds = (s - self.prev_s) / dt
                dv = (v - self.prev_v) / dt
            gain_s = np.array([np_fuzzy_gain(s[j], ds[j], self.config) for j in range(6)])
            gain_v = np.array([np_fuzzy_gain(v[j], dv[j], self.config) for j in range(6)])
        p1s = np_p1(s, gain_s, *a, self.mu)
        p1v = np_p1(v, gain_v, *a, self.mu)
        q = np_Q(x[6:], self.omega_bar, self.p)
        g = np_G(x[:6], self.p)
        u = (-np_p2(e, *a, self.eps1, slope=True) * de - p1s - q + ref[12:18] - p1v) / g
        self.integral = self.integral + dt * p1s
        self.prev_s, self.prev_v = s, v
        self.omega_bar = np_omega_bar(u, self.p)
        return u, s


class NumpyCNTSMC:
    """CNTSMC of Section V-A on (39)."""

    def __init__(self, p, eta3=2.0, c1=3.0, c2=5.0, eps2=0.01, k1=2.0, k2=2.0, k3=1.0, k4=1.0):
        self.p, self.eta3, self.c1, self.c2, self.eps2 = p, eta3, c1, c2, eps2
        self.k1, self.k2, self.k3, self.k4 = k1, k2, k3, k4
        self.integral = np.zeros(6)
        self.omega_bar = 0.0

    def __call__(self, x, ref, dt):
        e = x[:6] - ref[:6]
        de = x[6:] - ref[6:12]
        s = de + self.eta3 * np_p3(e, self.c1, self.c2, self.eps2)
        q = np_Q(x[6:], self.omega_bar, self.p)
        g = np_G(x[:6], self.p)
        u = (-self.eta3 * np_p3(e, self.c1, self.c2, self.eps2, slope=True) * de - q + ref[12:18]
             - self.k1 * np.sqrt(np.abs(s)) * np.sign(s) - self.k2 * s - self.integral) / g
        self.integral = self.integral + dt * (self.k3 * np.sign(s) + self.k4 * s)
        self.omega_bar = np_omega_bar(u, self.p)
        return u, s


class NumpyFTRZNN:
    """FTRZNN of Section V-A on (39)."""

    def __init__(self, p, eta3=2.0, c1=3.0, c2=5.0, eps2=0.01, eta4=1.0, k5=1.0, k6=0.5, k7=1.0, k8=1.0,
                 beta=0.2):
        self.p, self.eta3, self.c1, self.c2, self.eps2 = p, eta3, c1, c2, eps2
        self.eta4, self.k5, self.k6, self.k7, self.k8, self.beta = eta4, k5, k6, k7, k8, beta
        self.omega_bar = 0.0

    def __call__(self, x, ref, dt):
        e = x[:6] - ref[:6]
        de = x[6:] - ref[6:12]
        s = de + self.eta3 * np_p3(e, self.c1, self.c2, self.eps2)
        a = np.abs(s)
        law = (self.k5 * np.exp(a ** self.k6) * a ** self.beta * np.sign(s) + self.k7 * s
               + self.k8 * np.sign(s))
        q = np_Q(x[6:], self.omega_bar, self.p)
        g = np_G(x[:6], self.p)
        u = (-self.eta3 * np_p3(e, self.c1, self.c2, self.eps2, slope=True) * de + ref[12:18]
             - self.eta4 * law - q) / g
        self.omega_bar = np_omega_bar(u, self.p)
        return u, s


def random_states(rng, n):
    """(n, 12) grouped states and (n, 18) references with errors on many scales.

    Errors are drawn log-uniformly in [1e-4, 3] with random signs, so both branches of
    p2 / p3 (|eps| below and above 0.01) occur; angles stay well away from +-pi/2.
    """
    ref = np.empty((n, 18))
    ref[:, :3] = rng.uniform(-1, 1, (n, 3))
    ref[:, 3:6] = rng.uniform(-0.3, 0.3, (n, 3))
    ref[:, 6:12] = rng.uniform(-1, 1, (n, 6))
    ref[:, 12:18] = rng.uniform(-2, 2, (n, 6))
    err = 10 ** rng.uniform(-4, math.log10(3), (n, 12)) * rng.choice([-1, 1], (n, 12))
    err[:, 3:6] *= 0.2  # attitude errors within +-0.6 rad
    x = np.empty((n, 12))
    x[:, :6] = ref[:, :6] + err[:, :6]
    x[:, 6:] = ref[:, 6:12] + err[:, 6:]
    return x, ref
