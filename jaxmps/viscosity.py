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


def hyperviscous_acceleration(
    config: Config, params: Params, p: Pairs, lap_u: jnp.ndarray
) -> jnp.ndarray:
    """-nu4 <lap <lap u>>_i (n_fluid, 2) from the fluid's <lap u> (n_fluid, 2) over the pairs p.

    The outer Laplacian takes <lap u> = 0 on walls and dummies. The MPS Laplacian L being
    symmetric on the fluid, the term is -nu4 L^2 u there: it only removes kinetic energy."""
    nf = config.n_fluid
    full = jnp.zeros((config.n_total, 2), lap_u.dtype).at[:nf].set(lap_u)
    nu4 = hyperviscosity(config, params.hyperviscosity_coefficient, params.gravity)
    return -nu4 * operators.laplacian(config, p, full)[:nf]
