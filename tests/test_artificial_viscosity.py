"""Artificial viscosity (step.artificial_viscosity): approaching pairs, central, conservative."""

import math

import jax.numpy as jnp
import numpy as np
from conftest import fluid_only_config

from jaxmps.core import neighbors, operators
from jaxmps.core import step as step_module
from jaxmps.core.state import make_params


def _accel(c, x, u, alpha):
    x = jnp.asarray(x)
    table, _ = neighbors.build(c, x)
    p = operators.pairs(c, x, table)
    params = make_params(1e-3, av_alpha=alpha)
    return np.asarray(step_module.artificial_viscosity(c, params, p, jnp.asarray(u)))


def _cloud(seed: int, side: int = 8, l0: float = 0.1):
    """A side x side lattice moved by 0.15 l0 (normal), and random velocities (fixed seed)."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2) * l0 + 0.3
    x = g + 0.15 * l0 * rng.standard_normal(g.shape)
    return x, 0.2 * rng.standard_normal(g.shape)


def test_an_approaching_pair_is_pushed_apart_along_its_line_by_monaghans_pi():
    l0, alpha = 0.1, 2.0
    x = np.array([[0.5, 0.5], [0.5 + l0, 0.5]])
    c = fluid_only_config(x, l0, artificial_viscosity=True)
    u = np.array([[0.3, 0.2], [-0.3, 0.2]])  # approaching at 0.6 along x, common drift in y
    a = _accel(c, x, u, alpha)
    # Pi = alpha c l0 |v_ij . r_ij| / (r^2 + 0.01 l0^2), du_i = (d/n0) Pi (x_i - x_j)/r^2 w
    cs = math.sqrt(9.81 * l0)
    pi = alpha * cs * l0 * 0.6 * l0 / (l0**2 + 0.01 * l0**2)
    w = 2.1 - 1.0
    expected = 2 / c.n0 * pi * w / l0
    np.testing.assert_allclose(a[0], [-expected, 0.0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a[1], [expected, 0.0], rtol=1e-12, atol=1e-15)


def test_receding_or_sliding_pairs_are_left_alone():
    l0 = 0.1
    x = np.array([[0.5, 0.5], [0.5 + l0, 0.5]])
    c = fluid_only_config(x, l0, artificial_viscosity=True)
    receding = np.array([[-0.3, 0.0], [0.3, 0.0]])
    sliding = np.array([[0.0, 0.4], [0.0, -0.4]])
    np.testing.assert_array_equal(_accel(c, x, receding, 5.0), 0.0)
    np.testing.assert_array_equal(_accel(c, x, sliding, 5.0), 0.0)


def test_a_disordered_cloud_keeps_its_momentum_and_angular_momentum_and_loses_energy():
    l0 = 0.1
    x, u = _cloud(1)
    c = fluid_only_config(x, l0, artificial_viscosity=True)
    a = _accel(c, x, u, 3.0)
    assert np.abs(a).max() > 1e-3
    np.testing.assert_allclose(a.sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose((x[:, 0] * a[:, 1] - x[:, 1] * a[:, 0]).sum(), 0.0, atol=1e-12)
    assert (u * a).sum() < 0


def test_all_pairs_is_the_approaching_term_of_both_signs_and_still_dissipates():
    # av_pairs = "all": Pi_ij on receding pairs too, with the same formula, so that
    # a(u) = a_approaching(u) - a_approaching(-u); a receding pair is pulled together
    l0 = 0.1
    x, u = _cloud(2)
    c = fluid_only_config(x, l0, artificial_viscosity=True)
    both = _accel(c.replace(av_pairs="all"), x, u, 3.0)
    np.testing.assert_allclose(both, _accel(c, x, u, 3.0) - _accel(c, x, -u, 3.0), atol=1e-12)
    assert (u * both).sum() < 0
    pair = np.array([[0.5, 0.5], [0.5 + l0, 0.5]])
    receding = np.array([[-0.3, 0.0], [0.3, 0.0]])
    a = _accel(fluid_only_config(pair, l0, artificial_viscosity=True, av_pairs="all"), pair,
               receding, 5.0)  # fmt: skip
    assert a[0, 0] > 0 and a[1, 0] < 0


def test_reconstruction_leaves_a_linear_flow_alone_and_damps_noise():
    # av_reconstruction: Pi_ij acts on u_ij - (G_i + G_j) r_ij / 2; a linear velocity field
    # is explained by G on any disordered support with an inverse, the plain pairs are not
    l0 = 0.1
    x, noise = _cloud(4, side=10)
    linear = x @ np.array([[0.0, 1.0], [0.0, 0.0]]).T  # shear u = (y, 0)
    c = fluid_only_config(x, l0, artificial_viscosity=True, av_pairs="all")
    plain = _accel(c, x, linear, 3.0)
    rebuilt = _accel(c.replace(av_reconstruction=True), x, linear, 3.0)
    assert np.abs(plain).max() > 1e-2
    assert np.abs(rebuilt).max() < 1e-10 * np.abs(plain).max()
    a = _accel(c.replace(av_reconstruction=True), x, noise, 3.0)
    np.testing.assert_allclose(a.sum(axis=0), 0.0, atol=1e-12)  # pairwise: momentum kept
    assert (noise * a).sum() < 0


def test_reconstruction_runs_in_a_tank_with_walls(jit_step):
    from jaxmps import scenes

    s = scenes.hydrostatic(width=0.2, depth=0.1, l0=0.01, method="enhanced",
                           av_reconstruction=True, settle=0)  # fmt: skip
    state = s.state
    for _ in range(5):
        state, diag = jit_step(s.config, s.params, state)
    assert int(diag.flags) == 0
    assert np.isfinite(np.asarray(state.velocity)).all()
