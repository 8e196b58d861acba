"""Particle shifting regularises a perturbed lattice and leaves a regular one alone."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import fluid_only_config

from jaxmps.core import neighbors, operators, shifting
from jaxmps.scenes._build import fluid_block

L0 = 0.1


def _setup(x):
    c = fluid_only_config(x, L0, max_neighbors=70, row_capacity=80, shifting=True)
    table, stats = neighbors.build(c, jnp.asarray(x))
    assert int(stats.flags) == 0
    return c, operators.pairs(c, jnp.asarray(x), table)


def _interior(x):
    return np.all(np.abs(x - 0.8) < 0.3, axis=1)


def test_regular_lattice_is_left_unchanged():
    x = fluid_block(0.0, 0.0, 16, 16, L0)
    c, p = _setup(x)
    dr = shifting.shift(c, p, jnp.zeros(len(x), bool), 1.0, 0.05, 0.01)
    np.testing.assert_allclose(np.asarray(dr)[_interior(x)], 0.0, atol=1e-15)


def test_perturbed_lattice_moves_towards_regular():
    rng = np.random.default_rng(0)
    x0 = fluid_block(0.0, 0.0, 16, 16, L0)
    x = x0 + rng.uniform(-0.2, 0.2, x0.shape) * L0
    inner = _interior(x0)

    def disorder(pos):
        c, p = _setup(pos)
        close = np.where(np.asarray(p.dist) > 0, np.asarray(p.dist), np.inf).min(axis=1)
        return np.std(close[inner])

    before = disorder(x)
    for _ in range(20):
        c, p = _setup(x)
        dr = np.asarray(shifting.shift(c, p, jnp.zeros(len(x), bool), 1.0, 0.05, 0.01))
        assert np.abs(dr).max() <= c.method.shift_limit * L0 + 1e-15
        x = x + dr
    assert disorder(x) < 0.7 * before


def test_surface_particles_are_not_shifted_and_near_surface_only_tangentially():
    rng = np.random.default_rng(1)
    x = fluid_block(0.0, 0.0, 16, 8, L0) + rng.uniform(-0.15, 0.15, (128, 2)) * L0
    c, p = _setup(x)
    n = np.asarray(operators.number_density(p))
    surface = jnp.asarray(n < c.method.surface_beta * c.n0)
    dr = np.asarray(shifting.shift(c, p, surface, 1.0, 0.05, 0.01))
    assert np.all(dr[np.asarray(surface)] == 0)
    # the top layer below the surface must not be pushed out through the free surface
    top = (x[:, 1] > 0.55) & ~np.asarray(surface) & (np.abs(x[:, 0] - 0.8) < 0.4)
    assert top.any()
    assert np.mean(dr[top, 1]) < 0.2 * np.mean(np.abs(dr[top]))


@pytest.mark.parametrize("shift_surface", [False, True])
def test_with_shift_surface_a_gap_in_the_surface_row_closes_along_the_surface(shift_surface):
    x = fluid_block(0.0, 0.0, 16, 8, L0)
    top = x[:, 1].max()
    gap = np.array([0.85, top])
    x = x[np.hypot(*(x - gap).T) > 1e-9]  # one particle out of the top row
    c = fluid_only_config(
        x, L0, max_neighbors=70, row_capacity=80, shifting=True, shift_surface=shift_surface
    )
    table, _ = neighbors.build(c, jnp.asarray(x))
    p = operators.pairs(c, jnp.asarray(x), table)
    surface = operators.number_density(p) < c.method.surface_beta * c.n0
    dr = np.asarray(shifting.shift(c, p, surface, 1.0, 0.05, 0.01))
    beside = (np.abs(x[:, 1] - top) < 1e-9) & (np.abs(x[:, 0] - gap[0]) < 2.5 * L0)
    assert beside.sum() == 4 and np.asarray(surface)[beside].all()
    if not shift_surface:
        assert np.all(dr[np.asarray(surface)] == 0)
        return
    # each surface neighbour of the gap moves into it, along the row
    assert np.all(dr[beside, 0] * (gap[0] - x[beside, 0]) > 0)
    assert np.mean(np.abs(dr[beside, 1])) < 0.2 * np.mean(np.abs(dr[beside, 0]))


@pytest.mark.parametrize("coefficient", [0.0])
def test_zero_coefficient_means_no_shift(coefficient):
    x = fluid_block(0.0, 0.0, 8, 8, L0) + 0.01
    c, p = _setup(x)
    dr = shifting.shift(c, p, jnp.zeros(len(x), bool), 1.0, coefficient, 0.01)
    assert np.all(np.asarray(dr) == 0)
