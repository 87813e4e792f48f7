"""Per-episode draws: everything random about an episode comes from the drone's generator.

:func:`draw_episode` is the only place where an environment consumes randomness. The
single environments call it with ``self.np_random``; the vector environment calls it with
the generator of each drone (seeded ``seed + i``, as Gymnasium's ``SyncVectorEnv`` seeds
its sub-environments), so both draw the same episodes.

Draw order (fixed; a draw is skipped when its option is off):

1. the reference index, ``rng.integers(R)`` (only when R > 1 references are configured);
2. the plant's mass, inertia and drag scale factors, ``rng.uniform(low, high)`` each
   (only the factors given as ranges with low < high), in that order;
3. the disturbance (``random-hybrid`` only): the draws of
   :func:`quad_env.disturbances.sample_hybrid_disturbance` (offset(s), amplitudes,
   frequencies, phases), made by :func:`draw_hybrid_arrays` straight into arrays (the same
   generator calls and values, tested, without building the dataclass);
4. the initial state offsets, ``rng.uniform(-1, 1, 12) * spread`` (``initial_state="random"`` only);
5. the 64-bit sensor-noise key, ``rng.integers(0, 2**64, dtype=uint64)`` (always).
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np

from quad_env.envs.core import EnvParams, EnvTables, scaled_plant_vector
from quad_env.envs.noise import draw_noise_key


@dataclass
class Episode:
    """The random choices of one episode of one drone."""

    reference_index: int
    initial_state: np.ndarray       # (12,) grouped
    plant_scales: tuple             # (mass, inertia, drag)
    plant_vector: np.ndarray        # (16,) QuadrotorParams.as_array() of the episode's plant
    dist_offset: np.ndarray         # (6,)
    dist_amplitudes: np.ndarray     # (6, K)
    dist_frequencies: np.ndarray    # (6, K) rad/s
    dist_phases: np.ndarray         # (6, K)
    dist_onset: float
    noise_key: int
    dist_shared: bool = True        # the six channels of the sum of sinusoids are equal


def _hybrid_defaults() -> dict:
    from quad_env.disturbances import sample_hybrid_disturbance

    sig = inspect.signature(sample_hybrid_disturbance)
    return {k: v.default for k, v in sig.parameters.items() if k != "rng"}


_HYBRID_DEFAULTS: dict | None = None


def draw_hybrid_arrays(rng: np.random.Generator, ranges: dict, n_terms_out: int) -> tuple:
    """``sample_hybrid_disturbance(rng, **ranges).as_arrays()``, padded to ``n_terms_out`` terms.

    Makes the same generator calls, in the same order, with the same arithmetic, as
    :func:`quad_env.disturbances.sample_hybrid_disturbance` (whose defaults it reads), so
    the numbers are identical (tested); returns (offset (6,), amplitudes, frequencies
    [rad/s], phases (6, K), shared) where ``shared`` says the six channels are equal.
    """
    global _HYBRID_DEFAULTS
    if _HYBRID_DEFAULTS is None:
        _HYBRID_DEFAULTS = _hybrid_defaults()
    r = {**_HYBRID_DEFAULTS, **ranges}
    k = int(r["n_terms"])
    per_channel = bool(r["per_channel"])
    shape = (6, k) if per_channel else (k,)
    lo_c, hi_c = (float(v) for v in r["offset_range"])
    lo_a, hi_a = (float(v) for v in r["amplitude_range"])
    lo_f, hi_f = (float(v) for v in r["frequency_range_hz"])
    offset = rng.uniform(lo_c, hi_c, size=6 if per_channel else None)
    amps = rng.uniform(lo_a, hi_a, size=shape)
    freqs = 2.0 * math.pi * rng.uniform(lo_f, hi_f, size=shape)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=shape)
    out = [np.zeros((6, n_terms_out)) for _ in range(3)]
    for dst, src in zip(out, (amps, freqs, phases)):
        dst[:, :k] = src
    off = np.full(6, float(offset)) if not per_channel else np.asarray(offset, dtype=np.float64)
    return off, out[0], out[1], out[2], not per_channel


def draw_episode(params: EnvParams, tables: EnvTables, rng: np.random.Generator) -> Episode:
    """Draw one episode (module docstring gives the order of the draws)."""
    n_ref = len(params.references)
    idx = int(rng.integers(n_ref)) if n_ref > 1 else 0
    scales = []
    for lo, hi in (params.mass_scale, params.inertia_scale, params.drag_scale):
        scales.append(float(rng.uniform(lo, hi)) if hi > lo else lo)
    plant = scaled_plant_vector(tables.base_plant, *scales)
    k = tables.n_terms
    if params.random_disturbance:
        off, amp, freq, ph, shared = draw_hybrid_arrays(rng, dict(params.disturbance_ranges), k)
        onset = -np.inf if params.onset is None else params.onset
    else:
        off = np.zeros(6)
        amp = freq = ph = np.zeros((6, k))
        onset = -np.inf
        shared = True
    if params.initial_state == "paper":
        x0 = tables.paper_x0[idx].copy()
    elif params.initial_state == "random":
        x0 = tables.ref_start[idx] + rng.uniform(-1.0, 1.0, 12) * np.asarray(params.initial_spread)
    else:
        x0 = np.asarray(params.initial_state, dtype=np.float64).copy()
    key = draw_noise_key(rng)
    return Episode(reference_index=idx, initial_state=x0, plant_scales=tuple(scales), plant_vector=plant,
                   dist_offset=off, dist_amplitudes=amp, dist_frequencies=freq, dist_phases=ph,
                   dist_onset=float(onset), noise_key=key, dist_shared=shared)
