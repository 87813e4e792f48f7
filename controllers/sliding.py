"""The sliding variable (39) shared by CNTSMC and FTRZNN: ``s = eps' + eta3 P3(eps)``.

Section V-A unifies the comparison controllers on this surface, with p3 of (39) (its
misprinted smoothing coefficients read by analogy with iota_1, iota_2 of (12):
:func:`controllers.activations.p3_coefficients`).
"""

from __future__ import annotations

from typing import NamedTuple

import numba

from controllers.activations import check_positive, p3_coefficients, p3_scalar, p3_slope_scalar


class SurfaceP3(NamedTuple):
    """The surface (39) as the kernels read it (built by :func:`surface_p3`)."""

    eta3: float   #: eta_3 > 0
    ratio: float  #: c1 / c2 in (0, 1)
    eps2: float   #: epsilon_2 > 0
    l1: float     #: smoothing coefficient (2 - r) eps2^(r - 1)
    l2: float     #: smoothing coefficient (r - 1) eps2^(r - 2)


def surface_p3(eta3: float = 2.0, c1: float = 3.0, c2: float = 5.0, eps2: float = 0.01) -> SurfaceP3:
    """The validated :class:`SurfaceP3` (paper defaults: eta3 = 2, c1/c2 = 3/5, eps2 = 0.01)."""
    ratio, l1, l2 = p3_coefficients(c1, c2, eps2)
    check_positive("eta3", eta3)
    return SurfaceP3(float(eta3), ratio, float(eps2), l1, l2)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def sliding_p3(e, de, sp):
    """(s, p3'(e)) of (39) for one channel: s = eps' + eta3 p3(eps) and the slope of p3
    (the controllers' -eta3 dP3/deps eps' term)."""
    return de + sp.eta3 * p3_scalar(e, sp.ratio, sp.eps2, sp.l1, sp.l2), p3_slope_scalar(e, sp.ratio, sp.eps2,
                                                                                           sp.l1, sp.l2)
