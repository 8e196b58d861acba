"""jaxmps: a differentiable Moving Particle Semi-implicit (MPS) solver on JAX.

float64 is enabled on import (the default on CPU); build a scene with dtype="float32" for
single precision.
"""

import jax

jax.config.update("jax_enable_x64", True)

from jaxmps import compile_cache, presets, scenes  # noqa: E402
from jaxmps.calibrate import CalibrationError, calibrate  # noqa: E402
from jaxmps.config import DUMMY, FLUID, WALL, Config  # noqa: E402
from jaxmps.rollout import fit_capacities, rollout  # noqa: E402
from jaxmps.simulate import Result, SimulationError, simulate  # noqa: E402
from jaxmps.state import Params, State  # noqa: E402
from jaxmps.step import Diagnostics, step  # noqa: E402

__all__ = [
    "FLUID",
    "WALL",
    "DUMMY",
    "Config",
    "Params",
    "State",
    "Diagnostics",
    "step",
    "rollout",
    "fit_capacities",
    "simulate",
    "Result",
    "SimulationError",
    "scenes",
    "presets",
    "compile_cache",
    "calibrate",
    "CalibrationError",
]
__version__ = "0.1.0"
