import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps.core import kernels


@pytest.mark.parametrize(
    "re, n0, lam, count",
    [(2.1, 6.539697, 1.388351, 12), (3.1, 18.976417, 2.448472, 28), (4.0, 35.609223, None, 44)],
)
def test_lattice_constants_closed_form(re, n0, lam, count):
    n0_num, lam_num = kernels.lattice_constants(re)
    assert n0_num == pytest.approx(n0, abs=1e-6)
    if lam is not None:
        assert lam_num == pytest.approx(lam, abs=1e-6)
    assert kernels.lattice_neighbor_count(re) == count


def test_weight_values_and_support():
    r = jnp.array([0.0, 0.5, 1.0, 2.0, 2.1, 3.0])
    w = kernels.weight(r, 2.1)
    np.testing.assert_allclose(w, [0.0, 3.2, 1.1, 0.05, 0.0, 0.0], atol=1e-12)


def test_weight_gradient_finite_at_zero_distance():
    g = jax.grad(lambda r: kernels.weight(r, 2.1))(0.0)
    assert np.isfinite(g)
    assert jax.grad(lambda r: kernels.weight(r, 2.1))(1.0) == pytest.approx(-2.1)
