"""Floating-point precision: a float64 scene needs JAX's x64 mode.

`import jaxmps` leaves JAX's global configuration as the user has it. Building a float64 scene
(the default) with x64 off switches it on, once, and says so on the "jaxmps" logger (a
warning, so that it shows without any logging set up): without it JAX would silently compute
in float32. A float32 scene (`dtype="float32"`) leaves the configuration alone.
"""

from __future__ import annotations

import logging

import jax

log = logging.getLogger("jaxmps")


def require(dtype: str) -> None:
    """Make `dtype` ("float64" or "float32") computable: for float64, switch on
    jax_enable_x64 if it is off (with a logged notice)."""
    if dtype == "float64" and not jax.config.read("jax_enable_x64"):
        jax.config.update("jax_enable_x64", True)
        log.warning(
            "jaxmps: switched on JAX's float64 mode (jax_enable_x64) for a float64 scene; "
            "build scenes with dtype='float32' to keep JAX in single precision"
        )
