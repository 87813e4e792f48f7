"""The state of N drones of one environment and the one operation on it: reset some, step others.

:class:`DroneBatch` owns the records of :mod:`quad_env.envs.kernels` (lane-major arrays,
allocated once): :meth:`DroneBatch.write_episode` stores a drawn
:class:`~quad_env.envs.episode.Episode` in drone i's lanes, :meth:`DroneBatch.run` resets the
drones of one mask and steps those of another in a single compiled call. The single
environments hold a batch of one drone (run in the calling thread), the vector environment a
batch of N, in blocks of drones run on the calling thread or on all cores
(:attr:`DroneBatch.plan`). Output arrays are overwritten by each call: callers copy what they
hand out, or give a call that writes every drone fresh ones (:meth:`DroneBatch.renew_outputs`)
and hand those out. The properties give drone-major views ((N, 12), (N, 6)).
"""

from __future__ import annotations

import statistics
import time
from typing import NamedTuple

import numpy as np
from numba.core import event

from controllers.kernels import REF_ROWS, model_terms
from quad_env import _numba_cache
from quad_env.envs import kernels
from quad_env.envs.core import EnvParams, build_config, paper_initial_states
from quad_env.envs.episode import Episode, draw_episode
from quad_env.lanes import record_arrays
from quad_env.loop import BLOCK_SIZE, lane_width
from quad_env.model import PAPER_PLANT
from quad_env.parallel import ServedBlocks, compiled_entry, run_blocks, thread_count
from quad_env.params import PlantParams
from quad_env.plant import rk4_work
from quad_env.rotors import ROTOR_PLANT, RotorParams, inverse_tau

#: What a process says (once, on stderr) when an environment's kernels start compiling.
COMPILE_NOTICE = ("quad_env: compiling the environment's kernels for this configuration (up to about "
                  "three minutes on a 2-core machine, less once another environment has compiled; "
                  "cached for later runs) ...")


#: numba's compile event (a cache miss) for a function of ``quad_env.envs``: a configuration the
#: cache has not seen compiles for a minute or two at its first ``gym.make``/``reset``, which
#: without a word looks like a hang.
_COMPILE_LISTENER = _numba_cache.CompileNotice(COMPILE_NOTICE, modules="quad_env.envs")
event.register("numba:compile", _COMPILE_LISTENER)  # (once per process: a module runs once)

#: How a batch's calls run (:attr:`DroneBatch.plan`): on the calling thread, in blocks of up to
#: :data:`quad_env.loop.BLOCK_SIZE` drones, or on all threads, in blocks of
#: :meth:`DroneBatch.parallel_block` drones.
PLANS = ("serial", "parallel")

#: How the parallel plan hands its blocks to the other threads (:attr:`DroneBatch.handoff`).
HANDOFFS = ("served", "pool")

#: Calls of a vector env's batch that time each plan (after one untimed call of each), in one
#: run of calls per plan (the parallel plan's first call wakes its helper threads, which serve
#: the calls right after it: alternating the plans would time a wake-up in every parallel call);
#: the plan whose median is the smaller runs from then on (:attr:`DroneBatch.plan`).
PLAN_TRIALS = 5

#: The calls a vector env's batch takes to choose its plan that way (an untimed one and
#: :data:`PLAN_TRIALS` of each plan): step a new env this often before timing it.
PLAN_CALLS = 2 * (PLAN_TRIALS + 1)

#: A batch of at least this many serial blocks (of 128 drones: from 897 drones) runs in parallel without timing
#: the plans (the parallel plan was the faster there on every configuration measured: the
#: env-cost block of docs/PERFORMANCE.md times both at 1024 and 4096 drones), so that a moment
#: of load on one core cannot make it choose the serial plan for good.
PARALLEL_BLOCKS = 8


def faster_plan(trials: dict) -> str:
    """The plan (:data:`PLANS`) of the smaller median time in ``trials`` (plan: call times)."""
    return min(PLANS, key=lambda name: (statistics.median(trials[name]), name))


class ThreadData(NamedTuple):
    """One thread's kernel data (:meth:`DroneBatch.thread_data`) and the records it borrows."""

    data: kernels.EnvData        #: what env_blocks takes
    records: kernels.EnvRecords  #: data.records, the records the phases take
    scratch: kernels.EnvScratch  #: the thread's block-wide scratch lanes
    saved: tuple                 #: the thread's block-wide saved expert state


def _kernel_array(a, dtype) -> bool:
    """Whether ``a`` is an array the environment kernel takes as it is: C-contiguous, of ``dtype``."""
    return isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous


class DroneBatch:
    """The drones of one environment configuration (module docstring)."""

    def __init__(self, params: EnvParams, n: int, parallel: bool = False):
        self.params = params
        self.config = build_config(params)
        self.n = n = int(n)
        self.parallel = bool(parallel)
        self.paper_x0 = paper_initial_states(params)
        self.ref_start = np.ascontiguousarray(self.config.ref_tables[:, 0, :12])
        k = max(1, int(dict(params.disturbance_ranges).get("n_terms", 3))) if params.random_disturbance else 1
        self.n_terms = k
        base = params.plant.record()
        body = PlantParams(*(np.full(n, value) for value in base))
        if params.rotors:  # the rigid body per drone, tau_m per drone, w_max of the nominal motors
            tau = params.motor_tau[0]
            plant = RotorParams(body, np.full(n, inverse_tau(tau)), tau == 0.0,
                                float(params.vehicle.w_max))
            n_state, n_held = ROTOR_PLANT.state_size, ROTOR_PLANT.held_size
        else:
            plant, n_state, n_held = body, 12, PAPER_PLANT.held_size
        self.n_state = n_state
        # the (rows, N) lane arrays are w >= N wide (lane_width: rows spread over the cache sets);
        # the kernels step lanes 0..N-1 only
        self.width = w = lane_width(n)
        self.lanes = kernels.DroneLanes(
            x=np.zeros((n_state, w)), meas=np.zeros((n_state, w)), tilt=np.ones(n), expert_u=np.zeros((6, w)),
            expert_acc=np.zeros((6, w)), acc_prev=np.zeros((6, w)), action_prev=np.zeros((6, w)),
            control_prev=np.zeros((6, w)),
            delay_buffer=np.zeros((params.action_delay + 1, 6, w)),
            plant=plant,
            d_offset=np.zeros((6, w)), d_amplitude=np.zeros((6, k, w)), d_frequency=np.zeros((6, k, w)),
            d_phase=np.zeros((6, k, w)), d_onset=np.full(n, -np.inf), d_shared=np.zeros(n, dtype=np.bool_),
            d_rotation=np.zeros((4, 6, k, w)), noise_key=np.zeros(n, dtype=np.uint64),
            step=np.zeros(n, dtype=np.int64), reference=np.zeros(n, dtype=np.int64),
            status=np.zeros(n, dtype=np.int64))
        self.outputs = kernels.EnvOutputs(
            obs=np.zeros((n, params.obs_size), dtype=np.float32), reward=np.zeros(n),
            terminated=np.zeros(n, dtype=np.bool_), truncated=np.zeros(n, dtype=np.bool_),
            diverged=np.zeros(n, dtype=np.bool_), error=np.zeros((n, 6)),
            error_norm=np.zeros(n), control=np.zeros((n, 6)),
            residual=np.zeros((n, 6)), expert_control=np.zeros((n, params.control_size)))
        expert = params.expert
        if expert is not None:
            self.expert_record = expert.kernel_record()
            self.expert_state = expert.initial_state(n)
        else:
            self.expert_record = kernels.NoExpert(False)
            self.expert_state = ()
        # the expert's nominal model: the body of model (5), or the rotor vehicle (body and motors)
        self.nominal = params.vehicle.record() if params.rotors else params.nominal.record()
        self.plant_scales = np.ones((n, 3))
        self._all = np.ones(n, dtype=np.bool_)
        self._none = np.zeros(n, dtype=np.bool_)
        self._no_action = np.zeros((n, 6))
        # the parallel plan's arguments: the same arrays at every call (ServedBlocks), which
        # each call's masks are copied into; the actions are written into self.actions by the
        # vector env itself (no copy)
        self.actions = np.zeros((n, 6))
        self._reset_mask = np.zeros(n, dtype=np.bool_)
        self._active_mask = np.zeros(n, dtype=np.bool_)
        self._masks_plain = False  # (they hold _none and _all)
        self._served = None
        self._handoff = "served"
        self.control_size = params.control_size
        # the serial plan's blocks: as wide as the closed loop's where the batch allows (a block
        # costs a call a few microseconds whatever its width: the set-up of the loops of every
        # phase); the parallel plan's are narrower where the batch is small (parallel_block).
        # Every thread's scratch is one serial block wide.
        self.block = min(BLOCK_SIZE, max(1, n)) if self.parallel else max(1, n)
        self.n_blocks = -(-n // self.block)
        self._n_held = n_held
        self._thread_data: list = []
        self.data = self.thread_data(1)[0]
        self._serial = None
        self._set_outputs = None
        self._blocks = np.array([0, self.n_blocks], dtype=np.int64)
        self._plan = None if self.parallel else "serial"
        self._trials: dict = {name: [] for name in PLANS}

    def _scratch(self, width: int) -> kernels.EnvScratch:
        """Scratch lanes for a block of ``width`` drones (:func:`kernels.env_blocks`).

        ``disturbance`` must start at 0: where no disturbance acts (``EnvConfig.disturbed``) the
        kernel never writes it and the plant adds those zeros."""
        w, n_state, n_held, sub = int(width), self.n_state, self._n_held, self.params.substeps
        return kernels.EnvScratch(
            command=np.zeros((6, w)), action_lanes=np.zeros((6, w)), held=np.zeros((n_held, w)),
            work=rk4_work(n_state, w), last=np.zeros((n_state, w)),
            disturbance=np.zeros((sub, 3, 6, w)), reference=np.zeros((REF_ROWS, w)), now=np.zeros((18, w)),
            step_rows=np.zeros((kernels.STEP_ROWS, w)), obs_rows=np.zeros((self.params.obs_size, w), dtype=np.float32),
            expert_u=np.zeros((6, w)),
            sliding=np.zeros((6, w)), singular=np.zeros(w, dtype=np.bool_), terms=model_terms(w),
            bad=np.zeros(w, dtype=np.bool_), stepped=np.zeros(w, dtype=np.bool_),
            expert_ran=np.zeros(w, dtype=np.bool_), effort=np.zeros(w), smooth=np.zeros(w), variation=np.zeros(w),
            predicted=np.zeros((n_state, w)),
            pred_held=np.zeros((n_held, w)), pred_work=rk4_work(n_state, w), pred_command=np.zeros((6, w)),
            pred_zero=np.zeros((sub, 3, 6, w)))

    def thread_data(self, threads: int) -> list:
        """The :class:`kernels.EnvData` of the first ``threads`` threads (made on first use).

        They share the drones' records (state, outputs, the expert's state and parameters);
        each has its own scratch lanes and saved expert state, one block wide, which every
        block the thread runs reuses. ``data.records.scratch`` and ``data.experts.expert_saved``
        are those block-wide records (the NumPy arrays they borrow are kept here)."""
        while len(self._thread_data) < threads:
            scratch = self._scratch(self.block)
            expert = self.params.expert
            saved = expert.initial_state(self.block) if expert is not None else ()
            records = kernels.make_env_records(self.config, self.nominal, self.lanes, self.outputs, scratch)
            experts = kernels.make_expert_records(self.expert_record, self.expert_state, saved)
            data = kernels.make_env_data(records, experts)
            self._thread_data.append(ThreadData(data, records, scratch, saved))
        return [entry.data for entry in self._thread_data[:threads]]

    @property
    def records(self) -> kernels.EnvRecords:
        """The first thread's :class:`kernels.EnvRecords` (the records the phases take)."""
        return self._thread_data[0].records

    @property
    def scratch(self) -> kernels.EnvScratch:
        """The first thread's scratch lanes (block-wide; :meth:`thread_data`)."""
        return self._thread_data[0].scratch

    # ----------------------------------------------------------------------------------
    def draw(self, rng: np.random.Generator) -> Episode:
        """Draw an episode of this configuration from ``rng`` (:func:`~quad_env.envs.episode.draw_episode`)."""
        return draw_episode(self.params, self.paper_x0, self.ref_start, self.n_terms, rng)

    def write_episode(self, i: int, ep: Episode) -> None:
        """Store drone i's drawn episode (before :meth:`run` resets it)."""
        lanes = self.lanes
        lanes.reference[i] = ep.reference_index
        lanes.x[:12, i] = ep.initial_state
        body = lanes.plant.body if self.params.rotors else lanes.plant
        for column, value in zip(body, ep.plant.record()):
            column[i] = value
        if self.params.rotors:  # every rotor at the episode plant's hover speed
            lanes.plant.inv_tau[i] = inverse_tau(ep.motor_tau)
            lanes.x[12:, i] = np.sqrt(ep.plant.mass * ep.plant.gravity / (4.0 * ep.plant.lift_coefficient))
        self.plant_scales[i] = ep.plant_scales
        lanes.d_offset[:, i] = ep.dist_offset
        lanes.d_amplitude[:, :, i] = ep.dist_amplitudes
        lanes.d_frequency[:, :, i] = ep.dist_frequencies
        lanes.d_phase[:, :, i] = ep.dist_phases
        lanes.d_onset[i] = ep.dist_onset
        lanes.d_shared[i] = ep.dist_shared
        half = 0.5 * self.config.h * ep.dist_frequencies
        lanes.d_rotation[2, :, :, i] = np.cos(half)
        lanes.d_rotation[3, :, :, i] = np.sin(half)
        lanes.noise_key[i] = np.uint64(ep.noise_key)

    def run(self, reset: np.ndarray | None = None, active: np.ndarray | None = None, action=None) -> None:
        """One compiled call: reset the drones of ``reset``, step those of ``active`` with
        ``action`` (N, 6) float64 (the kernel clips it to [-1, 1]); the others are left as they are.

        ``reset`` and ``active`` are (N,) bool arrays, ``action`` an (N, 6) float64 array (the
        environments' own buffers). The call runs by :attr:`plan`, always through the kernel
        compiled for C-contiguous arrays of those types (:meth:`_serial_kernel`): a caller's
        strided array, or one of another type (float32 actions, 0/1 masks), is copied into one
        first, so that it costs a copy of N entries, not a compile of the kernel for its layout
        (a minute or more on a 2-core machine), and each plan takes what the other takes. An
        array of another shape is refused (ValueError): the kernel does not check its bounds."""
        reset = self._none if reset is None else reset
        active = self._none if active is None else active
        action = self._no_action if action is None else action
        if not (_kernel_array(reset, np.bool_) and _kernel_array(active, np.bool_)
                and _kernel_array(action, np.float64)):
            reset, active = (np.ascontiguousarray(a, dtype=np.bool_) for a in (reset, active))
            action = np.ascontiguousarray(action, dtype=np.float64)
        if reset.shape != self._all.shape or active.shape != self._all.shape:
            raise ValueError(f"DroneBatch.run takes masks of shape {self._all.shape}, "
                             f"got {reset.shape} and {active.shape}")
        if action.shape != self.actions.shape:
            raise ValueError(f"DroneBatch.run takes actions of shape {self.actions.shape}, got {action.shape}")
        threads = thread_count() if self.parallel and self.n > 8 else 1  # (n <= 8: one parallel block)
        plan = self._plan if threads > 1 else "serial"
        if plan is None and self.n_blocks >= PARALLEL_BLOCKS:
            self._plan = plan = "parallel"
        if plan is None:  # (timing the plans, one run of calls each: plan)
            plan = PLANS[sum(len(t) for t in self._trials.values()) // (PLAN_TRIALS + 1)]
            start = time.perf_counter()
            self._run(plan, threads, reset, active, action)
            self._trials[plan].append(time.perf_counter() - start)
            if sum(len(t) for t in self._trials.values()) == PLAN_CALLS:
                self._plan = faster_plan({k: t[1:] for k, t in self._trials.items()})  # (the first: untimed)
        else:
            self._run(plan, threads, reset, active, action)

    def _run(self, plan: str, threads: int, reset, active, action) -> None:
        """One call of :meth:`run` by ``plan`` (:data:`PLANS`), on ``threads`` threads if parallel."""
        if plan == "parallel":
            if self._handoff == "pool":
                block = self.parallel_block(threads)
                n_blocks = -(-self.n // block)
                threads = min(threads, n_blocks)
                per_thread = [(data, 0) for data in self.thread_data(threads)]
                run_blocks(kernels.env_blocks, n_blocks, block, reset, active, action, None,
                           per_thread=per_thread, threads=threads)
                return
            if self._served is None or self._served[0] != threads:
                self._served = (threads, self._served_blocks(threads))
            served = self._served[1]
            plain = reset is self._none and active is self._all  # (a step of all drones: the common call)
            if not (plain and self._masks_plain):
                np.copyto(self._reset_mask, reset)
                np.copyto(self._active_mask, active)
                self._masks_plain = plain
            if action is not self.actions and action is not self._no_action:  # (the latter: no drone steps)
                np.copyto(self.actions, action)
            served()
        else:
            if self._serial is None:
                self._serial = self._serial_kernel(reset, active, action)
            blocks = self._blocks
            blocks[0] = 0  # (the counter the one thread claims its blocks from)
            self._serial(blocks, self.block, reset, active, action, None, self.data, 0)

    def _served_blocks(self, threads: int) -> ServedBlocks:
        """The parallel plan's calls on ``threads`` threads (:class:`quad_env.parallel.ServedBlocks`):
        blocks of :meth:`parallel_block` drones, the batch's own masks and actions as arguments."""
        block = self.parallel_block(threads)
        n_blocks = -(-self.n // block)
        args = (block, self._reset_mask, self._active_mask, self.actions, None)
        if self._serial is None:
            self._serial = self._serial_kernel(self._reset_mask, self._active_mask, self.actions)
        return ServedBlocks(self._serial, n_blocks, threads, args, self.thread_data(min(threads, n_blocks)))

    @property
    def plan(self) -> str | None:
        """How the calls run: ``"serial"`` (on the calling thread, in blocks of :attr:`block`
        drones) or ``"parallel"`` (on all threads, in blocks of :meth:`parallel_block`); None
        while a vector env's batch of fewer than :data:`PARALLEL_BLOCKS` blocks is still timing
        the two (its first :data:`PLAN_CALLS` calls with several threads, a run of each; then the
        faster, :func:`faster_plan`); a larger batch's is ``"parallel"`` from its first call with
        several threads. A single environment's is ``"serial"``. Set it to fix a plan (None:
        choose again).

        The plan changes no number (each drone's step is its own, whatever its block and
        thread); only the time. A call on several threads pays for handing the blocks to the
        helper threads (:class:`quad_env.parallel.ServedBlocks`: a few microseconds while they
        serve successive calls, tens when one is woken through the pool) and for the second
        core's slower blocks; for a small batch of light drones that can be more than the second
        core gains, for a large batch or a costly step (the rotor plant's substeps) much less.

        The parallel plan's calls read the batch's own arrays (the helpers keep those of the
        call that woke them): the masks are copied into them, and the actions into
        :attr:`actions` unless they are that array (the vector env writes its actions there).
        """
        return self._plan

    @plan.setter
    def plan(self, value: str | None) -> None:
        if value is not None and value not in PLANS:
            raise ValueError(f"plan must be one of {', '.join(PLANS)} or None, got {value!r}")
        if value == "parallel" and not self.parallel:
            raise ValueError("a single environment's batch runs serially")
        self._plan = value
        self._trials = {name: [] for name in PLANS}

    @property
    def handoff(self) -> str:
        """How the parallel plan hands the blocks to the other threads (:data:`HANDOFFS`):
        ``"served"`` (the default; :class:`quad_env.parallel.ServedBlocks`: helper threads that
        serve successive calls from inside the kernel) or ``"pool"`` (each call submitted to a
        thread pool, :func:`quad_env.parallel.run_blocks`, as before 2026-12-24: what the
        comparison of scripts/env_cost.py runs against). The same numbers either way."""
        return self._handoff

    @handoff.setter
    def handoff(self, value: str) -> None:
        if value not in HANDOFFS:
            raise ValueError(f"handoff must be one of {', '.join(HANDOFFS)}, got {value!r}")
        self._handoff = value

    def parallel_block(self, threads: int) -> int:
        """Drones per block of the parallel plan on ``threads`` threads: at least two blocks per
        thread where the batch allows (the threads claim them one at a time, so a thread that
        the machine slows takes fewer), at most :attr:`block` (the scratch's width), at least 8."""
        return int(min(self.block, max(8, -(-self.n // (2 * threads)))))

    def _serial_kernel(self, reset, active, action):
        """:func:`kernels.env_blocks` compiled for this batch's argument types, called without
        the dispatcher.

        numba's dispatcher types every argument of every call (about 1.5 us here, an eighth
        of a single environment's step); a batch always passes the same types, so the
        compiled entry point is looked up once. The dispatcher is kept if it is not found.
        """
        # (the call compiles or loads the kernel for these types and runs no block: [0, 0])
        return compiled_entry(kernels.env_blocks, np.zeros(2, dtype=np.int64), self.block, reset, active, action,
                            None, self.data, 0)

    def stepper(self, action: np.ndarray):
        """A function of no arguments that steps every drone with ``action`` (the caller's
        (N, 6) float64 buffer, read at each call): :meth:`step` with its arguments bound once.

        A single environment's step calls it, skipping the two Python calls and the checks
        of :meth:`step` and :meth:`run`, which a one-drone step pays in full."""
        if self.parallel:
            return lambda: self.step(action)
        if self._serial is None:
            self._serial = self._serial_kernel(self._none, self._all, action)
        kernel, blocks, block, data = self._serial, self._blocks, self.block, self.data
        all_, none = self._all, self._none

        def step() -> None:
            blocks[0] = 0
            kernel(blocks, block, none, all_, action, None, data, 0)
        return step

    def renew_outputs(self, copy: bool = False) -> None:
        """Give the next calls new output arrays: uninitialised (``copy=False``), or copies of
        the current ones.

        A call writes every output of every drone it resets or steps (:class:`kernels.EnvOutputs`),
        so after a call that resets or steps all N drones the new arrays are complete and the
        caller can hand them out as they are: the vector env's step renews them before its call
        instead of copying about 1.5 MB of outputs after it (4096 drones) on one core. The
        arrays handed out before are not written again.
        """
        make = (lambda a: a.copy()) if copy else self._empty
        self.outputs = outputs = kernels.EnvOutputs(*(make(a) for a in self.outputs))
        if self._set_outputs is None:  # (the dispatcher's typing of the ten arrays took about 9 us per call)
            self._set_outputs = compiled_entry(kernels.set_outputs, self._thread_data[0].records, outputs)
        for entry in self._thread_data:
            self._set_outputs(entry.records, outputs)

    _empty = staticmethod(np.empty_like)  # (tests fill the new arrays instead, to see that a call writes them)

    def state_arrays(self) -> list:
        """Every array of the batch that carries state from one call to the next, in a fixed
        order: the drones' lanes (state, measurement, the episode's plant and disturbance, step
        counters, ...), the outputs, the expert's state and the plant scales. A batch made with
        the same parameters and these arrays' contents steps as this one does (what copying and
        pickling an environment rely on: :class:`quad_env.envs.snapshot.Snapshot`). The threads'
        scratch lanes are not among them: a call's scratch does not outlive it (a block's
        numbers do not depend on the thread that ran it before, tests/test_envs_vector.py), and
        the parameters, the configuration and the expert's gains are made from the parameters."""
        return list(record_arrays((self.lanes, self.outputs, self.expert_state, self.plant_scales)))

    def load_state_arrays(self, arrays) -> None:
        """Copy ``arrays`` (:meth:`state_arrays` of a batch of the same parameters and size) into
        this batch's own arrays, which its compiled records borrow."""
        own = self.state_arrays()
        if len(arrays) != len(own) or any(a.shape != b.shape or a.dtype != b.dtype for a, b in zip(own, arrays)):
            raise ValueError("these arrays are not the state of a batch of this configuration and size")
        for target, source in zip(own, arrays):
            np.copyto(target, source)

    def reset_rows(self, mask: np.ndarray | None = None) -> None:
        """Reset the drones in ``mask`` (all when None); their episodes must have been written."""
        self.run(reset=self._all if mask is None else mask)

    def step(self, action: np.ndarray, active: np.ndarray | None = None) -> None:
        """Step the ``active`` drones (all when None) with ``action`` (N, 6) float64."""
        self.run(active=self._all if active is None else active, action=action)

    # -- drone-major views (copy what you hand out) ----------------------------------------
    @property
    def x(self) -> np.ndarray:
        """(N, 12) true states, (N, 16) on the rotor plant (a view)."""
        return self.lanes.x[:, :self.n].T

    @property
    def meas(self) -> np.ndarray:
        """(N, 12) measured states (a view)."""
        return self.lanes.meas[:, :self.n].T

    @property
    def uexp(self) -> np.ndarray:
        """(N, 6) the expert's u at the current instant, (N, 4) rotor-speed commands on the rotor plant (a view)."""
        return self.lanes.expert_u[:self.control_size, :self.n].T

    @property
    def expert_control(self) -> np.ndarray:
        """(N, 6) residual env: the expert's u that the last call's steps started from (for the
        drones it reset, their first instant's: :attr:`uexp`), (N, 4) on the rotor plant (a view)."""
        return self.outputs.expert_control

    @property
    def err(self) -> np.ndarray:
        """(N, 6) true tracking error after the last call (a view)."""
        return self.outputs.error

    @property
    def ctrl(self) -> np.ndarray:
        """(N, 6) the u applied to the plant in the last step, (N, 4) rotor-speed commands on the
        rotor plant (a view)."""
        return self.outputs.control[:, :self.control_size]

    @property
    def resacc(self) -> np.ndarray:
        """(N, 6) residual_scale * action of the last step (a view)."""
        return self.outputs.residual

    @property
    def obs(self) -> np.ndarray:
        return self.outputs.obs

    @property
    def reward(self) -> np.ndarray:
        return self.outputs.reward

    @property
    def terminated(self) -> np.ndarray:
        return self.outputs.terminated

    @property
    def truncated(self) -> np.ndarray:
        return self.outputs.truncated

    @property
    def diverged(self) -> np.ndarray:
        return self.outputs.diverged

    @property
    def error_norm(self) -> np.ndarray:
        """(N,) Euclidean norm of the tracking error after the last call (a view)."""
        return self.outputs.error_norm

    @property
    def step_count(self) -> np.ndarray:
        return self.lanes.step

    @property
    def ref_idx(self) -> np.ndarray:
        return self.lanes.reference

    def reference_row(self, i: int) -> np.ndarray:
        """[Gamma_d, Gamma_d', Gamma_d''] of drone i at its current step."""
        tables = self.config.ref_tables
        k = min(int(self.lanes.step[i]), tables.shape[1] - 1)
        return tables[self.lanes.reference[i], k]
