"""Particle position shifting (Xu, Stansby & Laurence 2009), as used by Sun et al.

After each step every interior fluid particle moves by

    dr_i = C * rbar_i^2 * u_max * dt * sum_j r_ij / |r_ij|^3,     r_ij = r_i - r_j,

(j over neighbours within re_density, walls and dummies included, so particles are also kept
off the walls), where rbar_i is the mean distance to those neighbours and u_max the largest
fluid speed. The shift points away from crowded neighbours and vanishes on a regular lattice.
It is limited to |dr_i| <= shift_limit l0. Particles with a surface particle in their support
keep only the tangential part of the shift, dr - (dr . n) n with the outward normal
n = -sum_j r_ij w_ij / |...| (the direction away from the neighbours' weighted centre): with a
one-sided support the raw sum points out of the fluid, and following it swells the water
column (measured: the surface of a tank at rest rose by 5 l0 in 1 s without this projection).
Free-surface particles themselves (the PPE's surface set) are not shifted, or, with
`shift_surface`, shifted by that tangential part too, as Lind, Xu, Stansby & Rogers (2012,
J. Comput. Phys. 231:1499) do at the free surface: a gap in the surface row then closes along
the surface, where without it the particle below rises into it. C is a differentiable
parameter (Params.shift_coefficient).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxmps.core import fusion, operators
from jaxmps.core.config import Config
from jaxmps.core.operators import Pairs


def shift(
    config: Config, p: Pairs, surface: jnp.ndarray, u_max: jnp.ndarray, coefficient, dt
) -> jnp.ndarray:
    """The shift dr (n_fluid, d) of the fluid particles, from pairs at their current positions."""
    nf = config.n_fluid
    dist = p.dist[:nf]
    near = (dist > 0) & (dist < config.method.re_density * config.l0)
    safe = jnp.where(near, dist, 1.0)
    count = jnp.sum(near, axis=1)
    rbar = jnp.sum(jnp.where(near, dist, 0.0), axis=1) / jnp.maximum(count, 1)
    # r_ij = r_i - r_j = -pairs.r
    push = -operators.sum_along(p, jnp.where(near, 1.0 / safe**3, 0.0))
    dr = coefficient * (rbar**2 * u_max * dt)[:, None] * push
    # near the surface: tangential part only
    surface_nbr = near & (p.index[:nf] < config.n_active)
    surface_nbr = surface_nbr & fusion.take(surface, jnp.clip(p.index[:nf], 0, config.n_active - 1))
    near_surface = jnp.any(surface_nbr, axis=1) | surface[:nf]
    outward = -operators.sum_along(p, p.w_density[:nf])
    o2 = operators.dot(outward, outward)
    normal = outward / jnp.where(o2 > 0, jnp.sqrt(jnp.where(o2 > 0, o2, 1.0)), 1.0)[:, None]
    tangential = dr - operators.dot(dr, normal)[:, None] * normal
    dr = jnp.where(near_surface[:, None], tangential, dr)
    limit = config.method.shift_limit * config.l0
    size2 = operators.dot(dr, dr)
    too_far = size2 > limit**2
    dr = dr * jnp.where(too_far, limit / jnp.sqrt(jnp.where(too_far, size2, 1.0)), 1.0)[:, None]
    still = count == 0
    if not config.method.shift_surface:
        still = still | surface[:nf]
    return jnp.where(still[:, None], 0.0, dr)
