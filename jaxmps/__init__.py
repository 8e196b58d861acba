"""jaxmps: a differentiable Moving Particle Semi-implicit (MPS) solver on JAX.

Importing it leaves JAX's configuration alone; building a float64 scene (the default) switches
on JAX's x64 mode if it is off, with a logged notice (`jaxmps.core.precision`). Build a scene with
dtype="float32" for single precision.
"""

from importlib.metadata import version

from jaxmps import scenes
from jaxmps.app.calibrate import CalibrationError, calibrate
from jaxmps.app.calibrate_case import calibrate_case
from jaxmps.core import presets
from jaxmps.core.config import DUMMY, FLUID, WALL, Config
from jaxmps.core.motion import Heave, Pitch, Sampled, Sway
from jaxmps.core.probes import LevelProbe, PressureProbe
from jaxmps.core.state import Params, State
from jaxmps.core.step import Diagnostics, step
from jaxmps.driver import compile_cache
from jaxmps.driver.capacities import fit as fit_capacities
from jaxmps.driver.ensemble import EnsembleResult, ensemble
from jaxmps.driver.io import Result, load
from jaxmps.driver.rollout import rollout
from jaxmps.driver.simulate import SimulationError, simulate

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
    "ensemble",
    "EnsembleResult",
    "Result",
    "load",
    "Sway",
    "Heave",
    "Pitch",
    "Sampled",
    "PressureProbe",
    "LevelProbe",
    "SimulationError",
    "scenes",
    "presets",
    "compile_cache",
    "calibrate",
    "calibrate_case",
    "CalibrationError",
]
__version__ = version("jaxmps")
