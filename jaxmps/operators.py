"""MPS differential operators over the neighbour table (Koshizuka & Oka 1996), d = 2.

With r_ij = r_j - r_i and w_ij = w(|r_ij|):
    number density   n_i = sum_j w_ij                                        (re_density)
    Laplacian        <lap f>_i = 2d / (lambda0 n0) * sum_j (f_j - f_i) w_ij   (re_laplacian)
    gradient         <grad p>_i = d / n0 * sum_j (p_j - p^_i) r_ij / |r_ij|^2 w_ij
                     with p^_i = min(p_i, p_j over j in the support): the minimum-pressure form
                     that keeps the pairwise force repulsive (re_density)
    divergence       <div u>_i = d / n0 * sum_j (u_j - u_i) . r_ij / |r_ij|^2 w_ij
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxmps import kernels
from jaxmps.config import Config
from jaxmps.neighbors import NeighborTable

DIM = 2


class Pairs(NamedTuple):
    """Pair geometry of the active rows at one set of positions, column-major: one row per
    neighbour slot k, one column per active particle i (so a pass over the pairs reads one
    contiguous vector per slot, see `slot_values`).

    index (K, n_active): neighbour j in slot k of row i (padded with i itself);
    r (2, K, n_active): the components of r_ij = r_j - r_i (component-major: the passes add
    the two products of a dot product explicitly, which fuses, where a sum over a trailing
    axis of length 2 is a separate reduction per slot); dist = |r_ij|; w_density,
    w_laplacian: weights (zero on padded slots); active: the neighbour j is fluid or wall
    (has a pressure unknown).
    """

    index: jnp.ndarray
    r: jnp.ndarray
    dist: jnp.ndarray
    w_density: jnp.ndarray
    w_laplacian: jnp.ndarray
    active: jnp.ndarray


def slot_values(f: jnp.ndarray, index_k: jnp.ndarray) -> jnp.ndarray:
    """f_j for the neighbours of one slot (index_k of shape (n,); f of shape (N,) or (N, 2)).

    The pair passes sum these over the K slots in a Python loop. On XLA:CPU this fuses the
    K gathers and the reduction into one pass over the rows, where gathering the whole
    (K, n) block first materialises it (measured at 5k fluid particles: the vector Laplacian
    2.8 ms as a block gather, 0.5 ms slot by slot). Every index of a neighbour table is a
    valid particle (padding points at the row itself), hence "promise_in_bounds".
    """
    return f.at[index_k].get(mode="promise_in_bounds")


def pairs(config: Config, position: jnp.ndarray, table: NeighborTable) -> Pairs:
    """Pair vectors, distances and both weights for the active particles at `position`."""
    na = config.n_active
    # per coordinate: a (K, n) gather from a 1-D array is ~2x faster than of (N, 2) rows
    r = jnp.stack([position[:, c][table.index] - position[None, :na, c] for c in range(DIM)])
    dist2 = r[0] * r[0] + r[1] * r[1]
    real = table.mask & (dist2 > 0)
    dist = jnp.sqrt(jnp.where(real, dist2, 1.0))
    dist = jnp.where(real, dist, 0.0)
    w_n = kernels.weight(dist, config.re_density * config.l0)
    w_l = kernels.weight(dist, config.re_laplacian * config.l0)
    active = table.mask & (table.index < na)
    return Pairs(table.index, r, dist, w_n, w_l, active)


def number_density(p: Pairs) -> jnp.ndarray:
    """n_i = sum_j w(|r_ij|, re_density) over all neighbours (dummy walls included)."""
    return jnp.sum(p.w_density, axis=0)


def laplacian_coefficient(config: Config) -> float:
    """2d / (lambda0 n0) for the Laplacian radius."""
    return 2.0 * DIM / (config.lambda0 * config.n0_laplacian)


def laplacian(config: Config, p: Pairs, f: jnp.ndarray) -> jnp.ndarray:
    """<lap f>_i = 2d/(lambda0 n0) sum_j (f_j - f_i) w_ij for f of shape (N,) or (N, 2)."""
    fi = f[: config.n_active]
    acc = jnp.zeros_like(fi)
    for k in range(p.index.shape[0]):
        w = p.w_laplacian[k] if f.ndim == 1 else p.w_laplacian[k][:, None]
        acc = acc + w * (slot_values(f, p.index[k]) - fi)
    return laplacian_coefficient(config) * acc


def _inverse_dist2(p: Pairs) -> jnp.ndarray:
    return jnp.where(p.dist > 0, 1.0 / jnp.where(p.dist > 0, p.dist, 1.0) ** 2, 0.0)


def divergence(config: Config, p: Pairs, u: jnp.ndarray) -> jnp.ndarray:
    """<div u>_i = d/n0 sum_j (u_j - u_i) . r_ij / |r_ij|^2 w_ij (re_density)."""
    ui = u[: config.n_active]
    scale = _inverse_dist2(p) * p.w_density
    acc = jnp.zeros(ui.shape[0], u.dtype)
    for k in range(p.index.shape[0]):
        du = slot_values(u, p.index[k]) - ui
        acc = acc + (du[:, 0] * p.r[0, k] + du[:, 1] * p.r[1, k]) * scale[k]
    return DIM / config.n0 * acc


def pressure_gradient(config: Config, p: Pairs, pressure: jnp.ndarray) -> jnp.ndarray:
    """<grad p>_i = d/n0 sum_j (p_j - p^_i) r_ij / |r_ij|^2 w_ij.

    p^_i = min(p_i, min_j p_j) over the support (the minimum-pressure correction).
    `pressure` of shape (n_active,) uses fluid and wall neighbours only (classic walls); of
    shape (N,) it uses dummies too (their pressure from the Neumann condition).
    """
    na = config.n_active
    use = p.w_density > 0
    if pressure.shape[0] == na:
        use = use & p.active
    index = jnp.where(use, p.index, 0)  # dummies have no entry in an (n_active,) pressure
    slots = range(index.shape[0])
    p_min = pressure[:na]
    for k in slots:
        pj = slot_values(pressure, index[k])
        p_min = jnp.minimum(p_min, jnp.where(use[k], pj, jnp.inf))
    scale = jnp.where(use, _inverse_dist2(p) * p.w_density, 0.0)
    acc = jnp.zeros((na, DIM), pressure.dtype)
    for k in slots:  # one (n, 2) accumulator: two separate chains fuse badly (25x slower)
        c = (slot_values(pressure, index[k]) - p_min) * scale[k]
        acc = acc + c[:, None] * jnp.stack([p.r[0, k], p.r[1, k]], axis=-1)
    return DIM / config.n0 * acc
