"""Copying and pickling an environment: ``copy.deepcopy(env)``, ``pickle.dumps(env)``.

An environment's compiled records (:mod:`quad_env.envs.kernels`) borrow the NumPy arrays of
its :class:`~quad_env.envs.batch.DroneBatch` and cannot be pickled themselves. So a copy is
made the way the environment was: :class:`Snapshot` keeps the arguments its ``__init__`` was
called with, and a copy calls ``__init__`` with them (the compiled kernels come from the cache),
then takes over the original's attributes (its generator, episode, spaces, flags) and copies
its batch's state arrays (:meth:`DroneBatch.state_arrays`) into the new batch. The copy then
steps as the original would, bit for bit, from the same actions (tests/test_envs.py,
tests/test_envs_vector.py), and neither shares memory with the other.
"""

from __future__ import annotations

import numpy as np


class Snapshot:
    """Mixin of the environments: ``__getstate__`` / ``__setstate__`` by rebuilding (module docstring).

    A subclass calls :meth:`_keep_arguments` first thing in ``__init__``, names the attributes
    its ``__init__`` makes from those arguments and that cannot or need not be copied (the
    batch, compiled entry points, views of the batch's arrays) in :attr:`_rebuilt`, and says
    where its batch is (:attr:`_batch_attribute`).
    """

    _rebuilt: tuple = ()
    _batch_attribute: str = "_batch"

    def _keep_arguments(self, *args, **kwargs) -> None:
        """Remember ``__init__``'s arguments (a copy of the keyword dict: the caller's may change)."""
        self._init_arguments = (args, dict(kwargs))

    def __getstate__(self) -> dict:
        skip = set(self._rebuilt) | {self._batch_attribute, "_init_arguments"}
        return {"init": self._init_arguments,
                "attributes": {k: v for k, v in self.__dict__.items() if k not in skip},
                "arrays": [a.copy() for a in getattr(self, self._batch_attribute).state_arrays()]}

    def __setstate__(self, state: dict) -> None:
        args, kwargs = state["init"]
        type(self).__init__(self, *args, **kwargs)
        for name, value in state["attributes"].items():
            current = self.__dict__.get(name)
            if (isinstance(current, np.ndarray) and isinstance(value, np.ndarray)
                    and current.shape == value.shape and current.dtype == value.dtype):
                np.copyto(current, value)  # (into the array __init__ made: views of it stay views)
            else:
                self.__dict__[name] = value
        getattr(self, self._batch_attribute).load_state_arrays(state["arrays"])
