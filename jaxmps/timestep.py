"""Time-step limits of the semi-implicit step.

- Courant: u dt / l0 <= C (Config.courant_limit, 0.2 by default) for the reference speed
  u_ref of the scene (2 sqrt(g H), the Ritter front speed, unless a scene sets another);
- explicit viscosity: dt <= 0.1 l0^2 / nu for the MPS Laplacian at re = 3.1 l0;
- explicit hyperviscosity (Config.hyperviscosity): dt <= lambda0^2 / (64 nu4), half the
  bound dt nu4 rho(L)^2 <= 2 with the Gershgorin bound rho(L) <= 4d/lambda0 of the MPS
  Laplacian L.

A scene's default dt is the smallest of them (`default_dt`); `check_time_step` refuses a dt
past either before a run starts, naming the limit and the fix.
"""

from __future__ import annotations

import math

import numpy as np

from jaxmps.config import Config
from jaxmps.state import Params
from jaxmps.viscosity import hyperviscosity


def default_dt(config: Config, u_ref: float, nu: float, nu4: float = 0.0) -> float:
    """dt = min(C l0 / u_ref, 0.1 l0^2 / nu, lambda0^2 / (64 nu4)), C = config.courant_limit."""
    dt = config.courant_limit * config.l0 / u_ref
    return min(dt, viscous_dt_limit(config, nu), hyperviscous_dt_limit(config, nu4))


def viscous_dt_limit(config: Config, nu: float) -> float:
    """Explicit viscosity is stable for dt <= 0.1 l0^2 / nu (MPS Laplacian, re = 3.1 l0)."""
    return 0.1 * config.l0**2 / nu if nu > 0 else math.inf


def hyperviscous_dt_limit(config: Config, nu4: float) -> float:
    """Explicit hyperviscosity -nu4 L^2 u is stable for dt <= lambda0^2 / (32 nu4)
    (Gershgorin); half of that."""
    return config.lambda0**2 / (64 * nu4) if nu4 > 0 else math.inf


def check_time_step(config: Config, params: Params, u_ref: float) -> None:
    """Refuse a dt past the Courant limit (dt u_ref / l0 <= C) or the viscous limit. The
    Courant test allows the rounding of dt in its own precision (a float32 scene's default
    dt may round up past the limit by an ulp)."""
    dt = float(params.dt)
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    courant = dt * u_ref / config.l0
    rounding = 4 * float(np.finfo(np.asarray(params.dt).dtype).eps)
    if courant > config.courant_limit * (1 + max(rounding, 1e-9)):
        raise ValueError(
            f"dt = {dt:.3g} s gives a Courant number {courant:.3f} > {config.courant_limit} "
            f"(u_ref = {u_ref:.3g} m/s, l0 = {config.l0:.3g} m); use dt <= "
            f"{config.courant_limit * config.l0 / u_ref:.3g} s or raise courant_limit"
        )
    limit = viscous_dt_limit(config, float(params.nu))
    if dt > limit:
        raise ValueError(
            f"dt = {dt:.3g} s exceeds the explicit viscosity limit 0.1 l0^2/nu = {limit:.3g} s; "
            "reduce dt or nu"
        )
    if config.hyperviscosity:
        nu4 = float(hyperviscosity(config, params.hyperviscosity_coefficient, params.gravity))
        limit = hyperviscous_dt_limit(config, nu4)
        if dt > limit:
            raise ValueError(
                f"dt = {dt:.3g} s exceeds the explicit hyperviscosity limit lambda0^2/(64 nu4) = "
                f"{limit:.3g} s (nu4 = {nu4:.3g} m^4/s); reduce dt or "
                "hyperviscosity_coefficient"
            )
