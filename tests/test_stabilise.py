"""Dynamic stabilisation (step.stabilise): a close pair is restored to d_DS in one step."""

import jax.numpy as jnp
import numpy as np
from conftest import fluid_only_config

from jaxmps.core import neighbors, operators
from jaxmps.core import step as step_module


def _pairs(c, x):
    table, _ = neighbors.build(c, jnp.asarray(x))
    return operators.pairs(c, jnp.asarray(x), table, near=True)


def test_a_close_pair_at_rest_is_restored_to_the_ds_distance_with_momentum_kept():
    l0, dt = 0.1, 1e-3
    x = np.array([[0.5, 0.5], [0.5 + 0.6 * l0, 0.5]])
    c = fluid_only_config(x, l0, ds_distance=0.9)
    u = jnp.zeros((2, 2))
    new_x, new_u = step_module.stabilise(c, _pairs(c, x), jnp.asarray(x), u, dt)
    gap = float(jnp.linalg.norm(new_x[1] - new_x[0]))
    np.testing.assert_allclose(gap, 0.9 * l0, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(new_u.sum(axis=0)), 0.0, atol=1e-12)
    np.testing.assert_allclose(float(new_u[1, 0]), 0.15 * l0 / dt, rtol=1e-12)


def test_a_pair_separating_fast_enough_or_far_enough_is_left_alone():
    l0, dt = 0.1, 1e-3
    c_x = np.array([[0.5, 0.5], [0.5 + 0.6 * l0, 0.5]])
    c = fluid_only_config(c_x, l0, ds_distance=0.9)
    fast = jnp.asarray([[-0.2 * l0 / dt, 0.0], [0.2 * l0 / dt, 0.0]])  # 0.4 l0/dt apart
    _, u = step_module.stabilise(c, _pairs(c, c_x), jnp.asarray(c_x), fast, dt)
    np.testing.assert_array_equal(np.asarray(u), np.asarray(fast))
    far = np.array([[0.5, 0.5], [0.5 + l0, 0.5]])
    zero = jnp.zeros((2, 2))
    new_x, u = step_module.stabilise(c, _pairs(c, far), jnp.asarray(far), zero, dt)
    np.testing.assert_array_equal(np.asarray(u), 0.0)
    np.testing.assert_array_equal(np.asarray(new_x), far)
