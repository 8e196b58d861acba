"""Time-step limits of the semi-implicit step.

- Courant: u dt / l0 <= C (Config.courant_limit, 0.2 by default) for the reference speed
  u_ref of the scene (2 sqrt(g H), the Ritter front speed, unless a scene sets another);
- explicit viscosity: dt <= 0.1 l0^2 / nu for the MPS Laplacian at re = 3.1 l0.

A scene's default dt is the smaller of the two (`default_dt`); `check_time_step` refuses a dt
past either before a run starts, naming the limit and the fix.
"""

from __future__ import annotations

import math

import numpy as np

from jaxmps.core.config import Config
from jaxmps.core.state import Params


def default_dt(config: Config, u_ref: float, nu: float) -> float:
    """dt = min(C l0 / u_ref, 0.1 l0^2 / nu) with C = config.limits.courant_limit."""
    dt = config.limits.courant_limit * config.l0 / u_ref
    if nu > 0:
        dt = min(dt, viscous_dt_limit(config, nu))
    return dt


def viscous_dt_limit(config: Config, nu: float) -> float:
    """Explicit viscosity is stable for dt <= 0.1 l0^2 / nu (MPS Laplacian, re = 3.1 l0)."""
    return 0.1 * config.l0**2 / nu if nu > 0 else math.inf


def check_time_step(config: Config, params: Params, u_ref: float) -> None:
    """Refuse a dt past the Courant limit (dt u_ref / l0 <= C) or the viscous limit. The
    Courant test allows the rounding of dt in its own precision (a float32 scene's default
    dt may round up past the limit by an ulp)."""
    dt = float(params.dt)
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    courant = dt * u_ref / config.l0
    rounding = 4 * float(np.finfo(np.asarray(params.dt).dtype).eps)
    if courant > config.limits.courant_limit * (1 + max(rounding, 1e-9)):
        raise ValueError(
            f"dt = {dt:.3g} s gives a Courant number {courant:.3f} > {config.limits.courant_limit} "
            f"(u_ref = {u_ref:.3g} m/s, l0 = {config.l0:.3g} m); use dt <= "
            f"{config.limits.courant_limit * config.l0 / u_ref:.3g} s or raise courant_limit"
        )
    limit = viscous_dt_limit(config, float(params.nu))
    if dt > limit:
        raise ValueError(
            f"dt = {dt:.3g} s exceeds the explicit viscosity limit 0.1 l0^2/nu = {limit:.3g} s; "
            "reduce dt or nu"
        )
