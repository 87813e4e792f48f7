"""Dispatch of the compiled controllers by ``kind`` (see ``controllers.base``).

:func:`controller_step` is what the fused simulator and environment loops call for one
drone; :func:`controller_batch` steps a batch (used by ``Controller.__call__``).
"""

from __future__ import annotations

import numba
import numpy as np

from controllers.arptnsmc import arptnsmc_step
from controllers.base import KIND_ARPTNSMC, KIND_CNTSMC, KIND_FTRZNN
from controllers.cntsmc import cntsmc_step
from controllers.ftrznn import ftrznn_step


@numba.njit(cache=True, nogil=True)
def controller_step(kind, cp, pn, x, ref, cs, dt, u, s, q, g):
    """One control step of controller ``kind`` for one drone; returns a status (0 = ok).

    Parameters
    ----------
    kind : int
        KIND_ARPTNSMC, KIND_CNTSMC or KIND_FTRZNN.
    cp : (P,) float64
        The controller's ``parameter_vector()``.
    pn : (16,) float64
        The controller's nominal plant parameters (``QuadrotorParams.as_array()``).
    x : (12,) state, ref : (18,) [Gamma_d, Gamma_d', Gamma_d''], cs : controller state (updated).
    dt : float, the control period.
    u, s : (6,) outputs (control input, sliding variable); q, g : (6,) scratch.
    """
    if kind == KIND_ARPTNSMC:
        return arptnsmc_step(cp, pn, x, ref, cs, dt, u, s, q, g)
    if kind == KIND_CNTSMC:
        return cntsmc_step(cp, pn, x, ref, cs, dt, u, s, q, g)
    if kind == KIND_FTRZNN:
        return ftrznn_step(cp, pn, x, ref, cs, dt, u, s, q, g)
    return 3


@numba.njit(cache=True)
def controller_batch(kind, cp, pn, x, ref, cs, dt, u, s):
    """Step a batch: x (n, 12), ref (n, 18), cs (n, S) updated, u and s (n, 6) written."""
    q = np.empty(6)
    g = np.empty(6)
    worst = 0
    for i in range(x.shape[0]):
        status = controller_step(kind, cp, pn, x[i], ref[i], cs[i], dt, u[i], s[i], q, g)
        if status != 0:
            worst = status
    return worst
