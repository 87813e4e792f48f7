"""Per-episode draws: everything random about an episode comes from the drone's generator.

:func:`draw_episode` is the only place where an environment consumes randomness. The
single environments call it with ``self.np_random``; the vector environment calls it with
the generator of each drone (seeded ``seed + i``, as Gymnasium's ``SyncVectorEnv`` seeds
its sub-environments), so both draw the same episodes.

Draw order (fixed; a draw is skipped when its option is off):

1. the reference index, ``rng.integers(R)`` (only when R > 1 references are configured);
2. the plant's mass, inertia and drag scale factors, ``rng.uniform(low, high)`` each
   (only the factors given as ranges with low < high), in that order; then, on the rotor
   plant, the motor time constant tau_m (only when ``motor_tau`` is a range);
3. the disturbance (``random-hybrid`` only): :func:`quad_env.disturbances.sample_hybrid_disturbance`
   with the configured ranges (offset(s), amplitudes, frequencies, phases);
4. the initial state offsets, ``rng.uniform(-1, 1, 12) * spread`` (``initial_state="random"`` only);
5. the 64-bit sensor-noise key, ``rng.integers(0, 2**64, dtype=uint64)`` (always).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_env.envs.core import EnvParams
from quad_env.envs.noise import draw_noise_key
from quad_env.params import QuadrotorParams


@dataclass
class Episode:
    """The random choices of one episode of one drone."""

    reference_index: int
    initial_state: np.ndarray       # (12,) grouped
    plant_scales: tuple             # (mass, inertia, drag)
    plant: QuadrotorParams          # the episode's plant (the configured plant, scaled)
    dist_offset: np.ndarray         # (6,)
    dist_amplitudes: np.ndarray     # (6, K)
    dist_frequencies: np.ndarray    # (6, K) rad/s
    dist_phases: np.ndarray         # (6, K)
    dist_onset: float
    noise_key: int
    dist_shared: bool = True        # the six channels of the sum of sinusoids are equal
    motor_tau: float = 0.0          # rotors: the episode's tau_m [s]


def fixed_plant(params: EnvParams) -> tuple[QuadrotorParams, float] | None:
    """``(plant, motor_tau)`` of every episode when the configuration draws none of the plant's
    parameters (the mass, inertia and drag scales fixed and, on the rotor plant, tau_m fixed:
    step 2 of the draws is empty), else None. It is the plant :func:`draw_episode` gives each
    episode then, so the kernels may read one record for all drones (``EnvConfig.shared_plant``,
    :func:`quad_env.envs.core.build_config`)."""
    ranges = (params.mass_scale, params.inertia_scale, params.drag_scale)
    if any(hi > lo for lo, hi in ranges):
        return None
    lo, hi = params.motor_tau
    if params.rotors and hi > lo:
        return None
    return params.plant.scaled(*(lo for lo, _ in ranges)), lo


def draw_episode(params: EnvParams, paper_x0: np.ndarray, ref_start: np.ndarray, n_terms: int,
                 rng: np.random.Generator) -> Episode:
    """Draw one episode (module docstring gives the order of the draws).

    ``paper_x0`` (R, 12) and ``ref_start`` (R, 12) are the printed initial state and the
    reference's [Gamma_d(0), Gamma_d'(0)] of each configured reference; ``n_terms`` the
    sinusoid terms the batch holds (the disturbance's arrays are padded with zeros to it).
    """
    from quad_env.disturbances import sample_hybrid_disturbance

    n_ref = len(params.references)
    idx = int(rng.integers(n_ref)) if n_ref > 1 else 0
    scales = []
    for lo, hi in (params.mass_scale, params.inertia_scale, params.drag_scale):
        scales.append(float(rng.uniform(lo, hi)) if hi > lo else lo)
    plant = params.plant.scaled(*scales)
    lo, hi = params.motor_tau
    tau = float(rng.uniform(lo, hi)) if params.rotors and hi > lo else lo
    amp, freq, ph = (np.zeros((6, n_terms)) for _ in range(3))
    if params.random_disturbance:
        d = sample_hybrid_disturbance(rng, **dict(params.disturbance_ranges))
        off, a, w, p = d.as_arrays()
        for dst, src in zip((amp, freq, ph), (a, w, p)):
            dst[:, :src.shape[1]] = src
        onset = -np.inf if params.onset is None else params.onset
        shared = not d.per_channel
    else:
        off = np.zeros(6)
        onset = -np.inf
        shared = True
    if params.initial_state == "paper":
        x0 = paper_x0[idx].copy()
    elif params.initial_state == "random":
        x0 = ref_start[idx] + rng.uniform(-1.0, 1.0, 12) * np.asarray(params.initial_spread)
    else:
        x0 = np.asarray(params.initial_state, dtype=np.float64).copy()
    key = draw_noise_key(rng)
    return Episode(reference_index=idx, initial_state=x0, plant_scales=tuple(scales), plant=plant,
                   dist_offset=np.asarray(off, dtype=np.float64), dist_amplitudes=amp, dist_frequencies=freq,
                   dist_phases=ph, dist_onset=float(onset), noise_key=key, dist_shared=shared, motor_tau=tau)
