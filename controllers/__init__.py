"""Controllers of the paper: ARPTNSMC (18), its constant-gain ablation, CNTSMC and FTRZNN."""

import quad_env._numba_cache  # noqa: F401  (before any kernel is compiled)

from controllers.arptnsmc import ARPTNSMC, arptnsmc_constant
from controllers.base import Controller, SingularInputGainError
from controllers.cntsmc import CNTSMC
from controllers.ftrznn import FTRZNN
from controllers.fuzzy import FuzzyGainConfig, fuzzy_gain

CONTROLLERS = {
    "arptnsmc": ARPTNSMC,
    "arptnsmc-const": arptnsmc_constant,
    "cntsmc": CNTSMC,
    "ftrznn": FTRZNN,
}


def make_controller(name: str, **kwargs) -> Controller:
    """Build a controller by name: arptnsmc, arptnsmc-const, cntsmc or ftrznn."""
    key = str(name).lower().replace("_", "-")
    if key not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    return CONTROLLERS[key](**kwargs)


__all__ = ["ARPTNSMC", "CNTSMC", "FTRZNN", "CONTROLLERS", "Controller", "FuzzyGainConfig",
           "SingularInputGainError", "arptnsmc_constant", "fuzzy_gain", "make_controller"]
