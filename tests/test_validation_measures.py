"""The measures of jaxmps.post.validation on fields whose answer is known."""

import numpy as np
import pytest

from jaxmps import scenes
from jaxmps.core.config import FLUID
from jaxmps.driver.io import Result
from jaxmps.post import validation

RHO, G, DEPTH, L0 = 1000.0, 9.81, 0.2, 0.02


@pytest.fixture(scope="module")
def tank():
    return scenes.hydrostatic(width=0.4, depth=DEPTH, l0=L0, method="enhanced", settle=0)


def _interior(x):
    return (
        (x[:, 1] > 3 * L0)
        & (x[:, 1] < DEPTH - 3 * L0)
        & (x[:, 0] > 3 * L0)
        & (x[:, 0] < 0.4 - 3 * L0)
    )


def _frames(tank, count=3, seed=0):
    """`count` frames of the tank's particles, the interior fluid moved by up to 0.1 l0."""
    rng = np.random.default_rng(seed)
    x0 = np.asarray(tank.state.position)
    fluid = np.asarray(tank.kinds) == FLUID
    move = fluid & _interior(x0)
    frames = np.repeat(x0[None], count, axis=0)
    frames[:, move] += rng.uniform(-0.1, 0.1, (count, move.sum(), 2)) * L0
    return frames, fluid, move


def _result(tank, positions, pressures):
    return Result(
        scene="hydrostatic",
        times=np.linspace(1.0, 2.0, len(positions)),
        positions=positions,
        velocities=np.zeros_like(positions),
        pressures=pressures,
        kinds=np.asarray(tank.kinds),
        diagnostics={},
        config={"l0": L0},
        params={"rho": RHO, "gravity": np.array([0.0, -G])},
        meta={"depth": DEPTH},
    )


def test_the_lattice_has_the_reference_number_density(tank):
    x0 = np.asarray(tank.state.position)[None]
    eps = validation.number_density_deviation(tank.config, x0)[0]
    inner = _interior(x0[0][: tank.config.n_active])
    assert inner.sum() > 20
    np.testing.assert_allclose(eps[inner], 0.0, atol=1e-12)
    assert np.all(eps[~inner] < 1e-12)  # truncated supports only lose neighbours


def test_density_noise_finds_a_pressure_that_follows_the_density(tank):
    frames, fluid, _ = _frames(tank)
    eps = np.zeros(frames.shape[:2])
    eps[:, : tank.config.n_active] = validation.number_density_deviation(tank.config, frames)
    hydrostatic = RHO * G * (DEPTH - frames[..., 1])
    offset = np.array([0.0, 0.02, -0.03])[:, None]  # a whole-field shift per frame is removed
    pressures = hydrostatic + RHO * G * DEPTH * (4.0 * eps + offset)
    out = validation.density_noise(_result(tank, frames, pressures), tank.config, settle=0.0)
    assert out["noise_density_corr"] == pytest.approx(1.0, abs=1e-9)
    assert out["noise_per_density"] == pytest.approx(4.0, rel=1e-9)
    assert 1e-4 < out["density_rms"] < 0.1


def test_density_noise_sees_no_link_in_noise_of_its_own(tank):
    frames, fluid, _ = _frames(tank, seed=1)
    rng = np.random.default_rng(2)
    hydrostatic = RHO * G * (DEPTH - frames[..., 1])
    pressures = hydrostatic + RHO * G * DEPTH * 0.01 * rng.standard_normal(hydrostatic.shape)
    out = validation.density_noise(_result(tank, frames, pressures), tank.config, settle=0.0)
    assert abs(out["noise_density_corr"]) < 0.1
