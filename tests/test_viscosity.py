"""The hyperviscosity (viscosity.py): -nu4 <lap <lap u>> on a lattice, where its value is known."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import fluid_only_config

from jaxmps import kernels, neighbors, operators, scenes, timestep, viscosity
from jaxmps.scenes._build import fluid_block
from jaxmps.state import make_params

L0 = 0.1


@pytest.fixture(scope="module")
def lattice():
    x = fluid_block(0.0, 0.0, 24, 24, L0)
    c = fluid_only_config(x, L0, max_neighbors=60, row_capacity=60, hyperviscosity=True)
    pos = jnp.asarray(x)
    table, stats = neighbors.build(c, pos)
    assert int(stats.flags) == 0
    pairs = operators.pairs(c, pos, table)
    centre = np.array([1.2, 1.2])
    interior = np.all(np.abs(x - centre) < 0.45, axis=1)  # two Laplacian radii inside
    return c, pos, pairs, interior


def _symbol(c, k):
    """mu(k): the MPS Laplacian of sin(k x) on the unit lattice is mu(k) sin(k x),
    mu(k) = -2d/(lambda0 n0) sum_j w_j (1 - cos(k x_j))."""
    re = c.re_laplacian
    m = int(np.ceil(re))
    j = np.array([(a, b) for a in range(-m, m + 1) for b in range(-m, m + 1) if (a, b) != (0, 0)])
    r = np.hypot(j[:, 0], j[:, 1]) * L0
    w = np.where(r < re * L0, re * L0 / r - 1.0, 0.0)
    return -operators.laplacian_coefficient(c) * np.sum(w * (1.0 - np.cos(k * j[:, 0] * L0)))


@pytest.mark.parametrize("wavelength", [2.0, 4.0, 12.0])
def test_bi_laplacian_of_a_sine_is_its_symbol_squared(lattice, wavelength):
    """sin(k x) is an eigenfunction of the lattice Laplacian, so the term is -nu4 mu(k)^2 u
    at every particle two radii inside; for a long wave mu(k) -> -k^2 (nu4 k^4)."""
    c, pos, pairs, interior = lattice
    k = 2 * np.pi / (wavelength * L0)
    u = jnp.stack([jnp.sin(k * pos[:, 0]), jnp.zeros(pos.shape[0])], axis=1)
    params = make_params(1e-3, hyperviscosity_coefficient=3.0)
    a = np.asarray(viscosity.hyperviscous_acceleration(c, params, pairs, u))
    nu4 = float(viscosity.hyperviscosity(c, 3.0, (0.0, -9.81)))
    expected = -nu4 * _symbol(c, k) ** 2 * np.sin(k * np.asarray(pos[:, 0]))
    np.testing.assert_allclose(a[interior, 0], expected[interior], rtol=1e-9, atol=1e-12 * nu4)
    np.testing.assert_array_equal(a[:, 1], 0.0)


def test_the_symbol_tends_to_the_continuum_for_long_waves(lattice):
    """mu(k) / -k^2 -> 1 at second order: nu4 mu^2 -> nu4 k^4 for waves many l0 long."""
    c = lattice[0]
    error = [abs(_symbol(c, k) / k**2 + 1) for k in 2 * np.pi / (np.array([12.0, 24.0]) * L0)]
    assert error[0] < 0.1
    np.testing.assert_allclose(error[0] / error[1], 4.0, rtol=0.05)


def test_a_linear_velocity_field_is_not_damped_anywhere(lattice):
    """Exact for linear fields to the edge of the block (a cut support, as at a wall or the
    free surface): a shear flow past a wall or along the surface keeps its speed."""
    c, pos, pairs, interior = lattice
    params = make_params(1e-3, hyperviscosity_coefficient=3.0)
    u = pos @ jnp.array([[0.3, 2.0], [-1.0, 0.5]]).T + jnp.array([0.7, -0.2])
    a = np.asarray(viscosity.hyperviscous_acceleration(c, params, pairs, u))
    nu4 = float(viscosity.hyperviscosity(c, 3.0, (0.0, -9.81)))
    scale = nu4 * 2.0 / L0**3  # what a cut support leaves of |grad u| ~ 2 without the correction
    assert np.abs(a).max() < 1e-9 * scale
    assert not interior.all()


def test_the_square_lattice_mode_of_sliding_rows_is_damped_at_the_rate_it_grows(lattice):
    """Rows sliding in alternate directions (u_x = (-1)^row): the mode a fluid at rest grows
    at ~ sqrt(g/l0); at alpha = 3 the term damps it faster than sqrt(|g|/l0) inside."""
    c, pos, pairs, interior = lattice
    params = make_params(1e-3, hyperviscosity_coefficient=3.0)
    row = np.floor(np.asarray(pos[:, 1]) / L0).astype(int)
    u = jnp.stack([jnp.asarray((-1.0) ** row), jnp.zeros(pos.shape[0])], axis=1)
    a = np.asarray(viscosity.hyperviscous_acceleration(c, params, pairs, u))
    rate = -a[interior, 0] / np.asarray(u[interior, 0])
    np.testing.assert_allclose(rate, rate[0], rtol=1e-9)  # an eigenmode inside
    assert rate[0] > np.sqrt(9.81 / L0)


def test_nu4_scales_as_l0_to_the_three_and_a_half():
    c1 = scenes.hydrostatic(l0=0.02, hyperviscosity=True).config
    c2 = scenes.hydrostatic(l0=0.01, hyperviscosity=True).config
    ratio = viscosity.hyperviscosity(c1, 2.0, (0.0, -9.81)) / viscosity.hyperviscosity(
        c2, 2.0, (0.0, -9.81)
    )
    np.testing.assert_allclose(ratio, 2**3.5, rtol=1e-12)
    np.testing.assert_allclose(
        viscosity.hyperviscosity(c2, 2.0, (0.0, -9.81)), 2.0 * 0.01**3 * np.sqrt(9.81 * 0.01)
    )


def test_a_strong_hyperviscosity_shortens_the_default_step_and_a_longer_one_is_refused():
    s = scenes.hydrostatic(l0=0.01, hyperviscosity=True, hyperviscosity_coefficient=20.0)
    nu4 = float(viscosity.hyperviscosity(s.config, 20.0, (0.0, -9.81)))
    limit = timestep.hyperviscous_dt_limit(s.config, nu4)
    np.testing.assert_allclose(float(s.params.dt), limit, rtol=1e-12)
    assert limit < timestep.default_dt(s.config, s.meta["u_ref"], 1e-6)
    _, lam = kernels.lattice_constants(s.config.re_laplacian)
    np.testing.assert_allclose(limit, (lam * 0.01**2) ** 2 / (64 * nu4), rtol=1e-12)
    with pytest.raises(ValueError, match="hyperviscosity limit"):
        timestep.check_time_step(s.config, s.params.replace(dt=s.params.dt * 1.5), 1.0)
