"""The hyperviscosity of Config.hyperviscosity: a bi-Laplacian damping of the particle scale.

A fluid at rest carries its weight through the pair forces of the pressure gradient, and on a
particle arrangement those forces make particle-scale rearrangements grow: on the square
lattice, rows slide past each other in alternate directions at a rate ~ sqrt(|g|/l0), from
the gradient's dependence on the positions at a fixed pressure, whichever form of the
gradient (docs/decisions.md). Water's viscosity is orders of magnitude too small to stop
them, and a viscosity that could, damping every wavenumber k at nu k^2, would damp the waves
as well. The bi-Laplacian damps at nu4 k^4: the particle scale at the rate its growth needs,
a wave N l0 long N^2 times less than a viscosity that does the same there.

    du_i/dt = -nu4 <lap <lap u>>_i,   nu4 = alpha l0^3 sqrt(|g| l0),

alpha = Params.hyperviscosity_coefficient: nu4 (pi/l0)^4 ~ sqrt(|g|/l0) follows the growth
rate, and nu4 vanishes as l0^3.5 with the resolution. Hyperviscosity of this kind is the
standard selective dissipation of spectral and high-order methods (e.g. Boyd 2001, Chebyshev
and Fourier Spectral Methods, ch. 11; here with the MPS Laplacian of Koshizuka & Oka 1996
applied twice).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxmps import operators
from jaxmps.config import Config
from jaxmps.operators import Pairs
from jaxmps.state import Params


def hyperviscosity(config: Config, coefficient, gravity):
    """nu4 = alpha l0^3 sqrt(|g| l0) [m^4/s] for alpha = `coefficient` and the gravity vector
    (floats or arrays: the scene's time step and the step use the same formula)."""
    g2 = gravity[0] * gravity[0] + gravity[1] * gravity[1]
    return coefficient * config.l0**3.5 * g2**0.25


def fluid_laplacian(config: Config, p: Pairs, f: jnp.ndarray) -> jnp.ndarray:
    """<lap f>~_i (n_fluid,) of a scalar f (N,) over the fluid neighbours, exact for linear f:

        <lap f>~_i = 2d/(lambda0 n0) sum_j w_ij (f_j - f_i - G_i . r_ij),
        G_i = M_i^-1 sum_j w_ij (f_j - f_i) r_ij/|r_ij|^2,  M_i = sum_j w_ij r_ij (x) r_ij/|r_ij|^2,

    the MPS Laplacian (Koshizuka & Oka 1996) with the first moment of its support removed by
    the least-squares gradient G_i (the first-order correction of Khayyer & Gotoh 2010).
    Walls take no part, and a support cut by a wall or the free surface still gives zero
    for a linear field: the damping acts on the particle scale, not on a shear flow past a
    wall or along the surface."""
    nf = config.n_fluid
    index = p.index[:nf]
    w = jnp.where((index < nf) & (p.w_laplacian[:nf] > 0), p.w_laplacian[:nf], 0.0)
    rx, ry = p.rx[:nf], p.ry[:nf]
    inv2 = jnp.where(p.dist[:nf] > 0, 1.0 / jnp.where(p.dist[:nf] > 0, p.dist[:nf], 1.0) ** 2, 0.0)
    df = operators.difference(f, index)
    wr = w * inv2
    mxx, mxy, myy = jnp.sum(wr * rx * rx, 1), jnp.sum(wr * rx * ry, 1), jnp.sum(wr * ry * ry, 1)
    bx, by = jnp.sum(wr * df * rx, 1), jnp.sum(wr * df * ry, 1)
    det = mxx * myy - mxy * mxy
    ok = det > 1e-6 * (mxx + myy) ** 2  # neighbours on one line: no gradient to remove
    inv = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
    gx, gy = inv * (myy * bx - mxy * by), inv * (mxx * by - mxy * bx)
    residual = df - gx[:, None] * rx - gy[:, None] * ry
    return operators.laplacian_coefficient(config) * jnp.sum(w * residual, axis=1)


def hyperviscous_acceleration(
    config: Config, params: Params, p: Pairs, velocity: jnp.ndarray
) -> jnp.ndarray:
    """-nu4 <lap <lap u>~>~_i (n_fluid, 2) of the velocities (N, 2), by `fluid_laplacian`
    twice over the pairs p. On a lattice's interior it is -nu4 L^2 u with L the MPS
    Laplacian (a symmetric operator: the term removes kinetic energy there); it vanishes
    for every linear velocity field, wherever the particle is."""
    nf = config.n_fluid
    nu4 = hyperviscosity(config, params.hyperviscosity_coefficient, params.gravity)
    out = []
    for k in range(2):
        inner = fluid_laplacian(config, p, velocity[:, k])
        full = jnp.zeros(config.n_total, velocity.dtype).at[:nf].set(inner)
        out.append(-nu4 * fluid_laplacian(config, p, full))
    return jnp.stack(out, axis=1)
