"""Time-step limits of the semi-implicit step.

- Courant: u dt / l0 <= C (Config.courant_limit, 0.2 by default) for the reference speed
  u_ref of the scene (2 sqrt(g H), the Ritter front speed, unless a scene sets another);
- explicit viscosity: dt <= 0.1 l0^2 / nu for the MPS Laplacian at re = 3.1 l0.

A scene's default dt is the smaller of the two (`default_dt`); `check_time_step` refuses a dt
past either before a run starts, naming the limit and the fix. With Config.adaptive_dt the
step follows the flow instead (`next_dt`), chosen inside the compiled loop from the step
just taken.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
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


RUNGS_PER_OCTAVE = 4  # adaptive steps lie on the ladder dt_ref 2^(k/4), k integer


def next_dt(
    config: Config, params: Params, dt: jnp.ndarray, u_max: jnp.ndarray, a_max: jnp.ndarray
) -> jnp.ndarray:
    """The adaptive step after a step of (proposed) size dt that left the fluid's largest
    speed u_max and acceleration a_max (the larger of the explicit and the pressure parts,
    so that a tank at rest is bounded by g and not by their zero sum):

        dt' <= C l0 / (u + a dt')      Courant number C of the speed reached within dt'
        dt' <= C_f sqrt(l0 / a)         force limit (Monaghan 1992's, C_f = force_limit)
        dt' <= 0.1 l0^2 / nu            explicit viscosity
        dt' <= r dt_ref                 ceiling, r = max_dt_ratio (1: the scene's step)
        dt' <= 2^(1/4) dt               growth of at most one rung per step

    rounded down to the ladder dt_ref 2^(k/4). The ladder makes the sequence piecewise
    constant in the flow: a small change of a parameter leaves it as it is, so the gradient
    of a run holds it constant (stop_gradient) and is the exact one wherever no step
    changes rung. The first form is dt'(u + a dt') = C l0 solved for dt'; it keeps the
    Courant number of the step's own end velocity at C when the flow accelerates.
    """
    c, cf, l0 = config.limits.courant_limit, config.limits.force_limit, config.l0
    u, a = jax.lax.stop_gradient(u_max), jax.lax.stop_gradient(a_max)
    tiny = jnp.finfo(jnp.result_type(u)).tiny
    courant = 2 * c * l0 / jnp.maximum(u + jnp.sqrt(u * u + 4 * a * c * l0), tiny)
    force = cf * jnp.sqrt(l0 / jnp.maximum(a, tiny))
    viscous = 0.1 * l0**2 / jnp.maximum(jax.lax.stop_gradient(params.nu), tiny)
    ceiling = config.limits.max_dt_ratio * jax.lax.stop_gradient(params.dt_ref)
    limit = jnp.minimum(jnp.minimum(jnp.minimum(courant, force), viscous), ceiling)
    grown = _rung(params, dt, jnp.round) + 1
    return _on_ladder(params, jnp.minimum(_rung(params, limit, jnp.floor), grown), dt)


def retry_dt(config: Config, params: Params, dt: jnp.ndarray, courant: jnp.ndarray) -> jnp.ndarray:
    """The step to try again with after a step of size dt ended at a Courant number past
    the limit: dt C / courant (with 10 % to spare), rounded down to the ladder."""
    target = 0.9 * dt * config.limits.courant_limit / courant
    return _on_ladder(params, _rung(params, target, jnp.floor), dt)


def _rung(params: Params, dt: jnp.ndarray, rounding) -> jnp.ndarray:
    """k with dt = dt_ref 2^(k/4), rounded by `rounding`."""
    ref = jax.lax.stop_gradient(params.dt_ref)
    k = jnp.log2(jax.lax.stop_gradient(dt) / ref) * RUNGS_PER_OCTAVE
    return rounding(k + 1e-9 if rounding is jnp.floor else k)


def _on_ladder(params: Params, k: jnp.ndarray, like: jnp.ndarray) -> jnp.ndarray:
    ref = jax.lax.stop_gradient(params.dt_ref)
    return (ref * 2.0 ** (k / RUNGS_PER_OCTAVE)).astype(jnp.result_type(like))
