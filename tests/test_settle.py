"""A tank at rest starts from the scheme's own rest state (`driver.settle`): the first step
from it leaves the pressure hydrostatic and the water at rest, where the first step from the
lattice lies a tenth of rho g h (classic: six tenths) below hydrostatic."""

import jax
import numpy as np
import pytest

import jaxmps
from jaxmps import scenes

RHO_G = 1000.0 * 9.81


def _tank(method: str, **options):
    return scenes.hydrostatic(width=0.2, depth=0.1, l0=0.005, method=method, **options)


def _first_step(scene) -> tuple[float, float]:
    """The interior RMS of (p - rho g (h - y)) / (rho g h) after one step, and the fastest
    fluid particle then [m/s]."""
    c, h = scene.config, scene.meta["depth"]
    new, diag = jax.jit(jaxmps.step, static_argnums=0)(c, scene.params, scene.state)
    y, p = np.asarray(new.position[: c.n_fluid, 1]), np.asarray(new.pressure[: c.n_fluid])
    interior = np.asarray(scene.state.position[: c.n_fluid, 1]) < h - 3 * c.l0
    deviation = (p - RHO_G * (h - y))[interior] / (RHO_G * h)
    return float(np.sqrt(np.mean(deviation**2))), float(diag.u_max)


@pytest.mark.parametrize("method", ["classic", "sun", "enhanced"])
def test_the_first_step_from_the_settled_tank_is_hydrostatic(method):
    lattice, settled = _tank(method, settle=0), _tank(method)
    # measured at h/20: 0.62 / 0.115 / 0.107 rho g h from the lattice (classic / sun /
    # enhanced), 0.0053 / 0.0049 / 0.0013 settled; the fastest particle 10x slower
    (rms_lattice, u_lattice), (rms_settled, u_settled) = map(_first_step, (lattice, settled))
    assert rms_lattice > 0.1
    assert rms_settled < 0.01
    assert u_settled < 0.2 * u_lattice


def test_settling_moves_the_particles_a_little_and_leaves_them_at_rest():
    lattice, settled = _tank("enhanced", settle=0), _tank("enhanced")
    c = settled.config
    moved = np.abs(np.asarray(settled.state.position - lattice.state.position)) / c.l0
    assert 0 < moved.max() < 0.05  # measured 0.015 l0, the top corners
    assert np.array_equal(moved[c.n_fluid :], np.zeros_like(moved[c.n_fluid :]))
    assert not np.any(np.asarray(settled.state.velocity))
    assert float(settled.state.time) == 0.0 and int(settled.state.step) == 0
    assert settled.meta["settle"] > 0 and lattice.meta["settle"] == 0
    # the start pressure is the settled one, hydrostatic within a percent of rho g h
    h, nf = settled.meta["depth"], c.n_fluid
    y, p = np.asarray(settled.state.position[:nf, 1]), np.asarray(settled.state.pressure[:nf])
    assert np.abs(p - RHO_G * (h - y))[y < h - 3 * c.l0].max() < 0.01 * RHO_G * h


def test_settle_zero_keeps_the_lattice():
    s = _tank("enhanced", settle=0)
    x = np.asarray(s.state.position[: s.config.n_fluid]) / s.config.l0
    np.testing.assert_allclose(x - np.floor(x), 0.5, atol=1e-9)


@pytest.mark.parametrize("value", [-1, 1.5, True, "200", None])
def test_a_settle_that_is_not_a_whole_number_of_steps_is_refused(value):
    with pytest.raises(ValueError, match="settle must be a whole number"):
        scenes.hydrostatic(l0=0.05, settle=value)


def test_a_step_too_large_to_settle_with_is_refused_before_the_relaxation():
    with pytest.raises(ValueError, match="Courant number"):
        scenes.hydrostatic(l0=0.05, dt=0.05)
    assert scenes.hydrostatic(l0=0.05, dt=0.05, settle=0).meta["settle"] == 0
