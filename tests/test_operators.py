"""MPS operators on a regular lattice, where their answers are exact at interior particles."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import fluid_only_config

from jaxmps.core import neighbors, operators
from jaxmps.scenes._build import fluid_block

L0 = 0.1


@pytest.fixture(scope="module")
def lattice():
    x = fluid_block(0.0, 0.0, 16, 16, L0)
    c = fluid_only_config(x, L0, max_neighbors=60, row_capacity=60)
    pos = jnp.asarray(x)
    table, stats = neighbors.build(c, pos)
    assert int(stats.flags) == 0
    pairs = operators.pairs(c, pos, table)
    centre = np.array([0.8, 0.8])
    interior = np.all(np.abs(x - centre) < 0.3, axis=1)  # 4 l0 away from the edges
    return c, pos, pairs, interior


def test_number_density_is_n0_inside(lattice):
    c, _, pairs, interior = lattice
    n = np.asarray(operators.number_density(pairs))
    np.testing.assert_allclose(n[interior], c.n0, rtol=1e-12)
    assert n[~interior].min() < c.n0  # edge particles see fewer neighbours


def test_laplacian_of_quadratic(lattice):
    c, pos, pairs, interior = lattice
    f = jnp.sum((pos - 0.37) ** 2, axis=1)  # lap f = 2 d = 4
    lap = np.asarray(operators.laplacian(c, pairs, f))
    np.testing.assert_allclose(lap[interior], 4.0, rtol=1e-10)


def test_gradient_of_linear_pressure(lattice):
    c, pos, pairs, interior = lattice
    a = jnp.array([3.0, -2.0])
    p = pos @ a + 10.0
    g = np.asarray(operators.pressure_gradient(c, pairs, p))
    np.testing.assert_allclose(g[interior], np.broadcast_to(a, g[interior].shape), rtol=1e-10)


def test_divergence_of_linear_velocity(lattice):
    c, pos, pairs, interior = lattice
    m = jnp.array([[1.5, 0.3], [-0.7, 0.25]])
    u = pos @ m.T
    div = np.asarray(operators.divergence(c, pairs, u))
    np.testing.assert_allclose(div[interior], 1.75, rtol=1e-10)


def test_pressure_gradient_is_repulsive_for_uniform_pressure(lattice):
    c, pos, pairs, interior = lattice
    # uniform pressure: the minimum-pressure form gives zero inside and no attraction at edges
    g = np.asarray(operators.pressure_gradient(c, pairs, jnp.full(pos.shape[0], 5.0)))
    np.testing.assert_allclose(g, 0.0, atol=1e-12)
