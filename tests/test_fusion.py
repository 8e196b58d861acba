"""fusion.materialised: the identity, kept by the compiler as a buffer boundary."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps import fusion


def test_materialised_returns_the_arrays_and_differentiates_as_the_identity():
    x = jnp.linspace(0.5, 2.0, 7)
    k = jnp.arange(7, dtype=jnp.int32)
    y, j = jax.jit(fusion.materialised)(x * 3.0, k + 1)
    np.testing.assert_array_equal(y, x * 3.0)
    np.testing.assert_array_equal(j, k + 1)
    grad = jax.grad(lambda x: jnp.sum(fusion.materialised(x**2)[0]))(x)
    np.testing.assert_allclose(grad, 2 * x, rtol=1e-15)
    batched = jax.vmap(lambda v: fusion.materialised(v * 2.0)[0])(jnp.stack([x, -x]))
    np.testing.assert_array_equal(batched, jnp.stack([2 * x, -2 * x]))


def test_a_nan_in_front_poisons_the_float_arrays_only():
    x = jnp.array([jnp.nan, 1.0, 2.0])
    k = jnp.arange(3)
    y, j = jax.jit(fusion.materialised)(x, k)
    assert bool(jnp.all(jnp.isnan(y)))
    np.testing.assert_array_equal(j, k)


def test_the_compiler_keeps_the_conditional():
    """If XLA learns to fold the cond away, the fusion boundary (and the measured speed-up of
    the step, README "Performance", session 6) is lost silently: fail here instead."""
    f = jax.jit(lambda x: fusion.materialised(x * 2.0)[0] + 1.0)
    hlo = f.lower(jnp.ones(64)).compile().as_text()
    assert "conditional(" in hlo
