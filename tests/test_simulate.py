"""The host driver: capacity regrowth, stop-with-a-reason, and nothing lost on failure."""

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.core import timestep
from jaxmps.driver import io


def test_scene_keeps_the_capacities_it_is_given():
    sized = scenes.dam_break(l0=0.146 / 8)
    given = scenes.dam_break(l0=0.146 / 8, row_capacity=37, ppe_neighbors=31)
    assert (given.config.capacity.row_capacity, given.config.capacity.ppe_neighbors) == (37, 31)
    # the ones left out are sized as before
    assert given.config.capacity.max_neighbors == sized.config.capacity.max_neighbors
    assert given.config.capacity.near_neighbors == sized.config.capacity.near_neighbors
    assert sized.config.capacity.row_capacity != 37


def test_capacity_overflow_regrows_and_gives_the_same_answer(tmp_path):
    s = scenes.dam_break(l0=0.146 / 8)
    ref = jaxmps.simulate(s, 0.02, progress=False, save_every=5)
    small = scenes.Scene(
        s.name,
        s.config.replace(max_neighbors=8, row_capacity=6, ppe_neighbors=5, near_neighbors=4),
        s.params,
        s.state,
        s.kinds,
        s.meta,
    )
    r = jaxmps.simulate(small, 0.02, progress=False, save_every=5, out=tmp_path)
    # grown at least once (the carried neighbour table reports the row and K needs of one
    # search together, so one regrow may fix both)
    assert r.summary["regrows"] >= 1
    assert r.summary["max_neighbors"] >= int(ref.diagnostics["max_neighbors"].max())
    assert r.summary["ppe_neighbors"] >= int(ref.diagnostics["ppe_neighbors"].max())
    assert r.summary["near_neighbors"] >= int(ref.diagnostics["near_neighbors"].max())
    np.testing.assert_allclose(r.positions, ref.positions, rtol=0, atol=1e-12)
    assert io.load(tmp_path / "result.h5").status == "complete"


def _shot_up(escape_limit: float):
    """The dam break with its top surface particle shot out of the domain at 6 m/s."""
    s = scenes.dam_break(l0=0.146 / 8, escape_limit=escape_limit)
    top = int(np.argmax(np.asarray(s.state.position[: s.config.n_fluid, 1])))
    vel = s.state.velocity.at[top].set(jnp.array([0.0, 6.0]))
    shot = scenes.Scene(s.name, s.config, s.params, s.state.replace(velocity=vel), s.kinds, s.meta)
    return shot, top


def test_a_splash_that_leaves_the_domain_is_parked_and_counted(tmp_path):
    shot, top = _shot_up(0.01)
    with pytest.warns(UserWarning, match="Courant"):
        r = jaxmps.simulate(shot, 0.2, progress=False, save_every=20, out=tmp_path)
    assert r.status == "complete" and r.summary["escaped_particles"] == 1
    escaped = r.diagnostics["escaped"]
    assert escaped[0] == 0 and escaped[-1] == 1 and np.all(np.diff(escaped) >= 0)
    out = int(np.argmax(escaped))  # the first step after which it is outside
    hi = shot.config.domain_hi[1]
    # parked once outside the cell grid, whose top lies at or above domain_hi
    grid_top = shot.config.domain_lo[1] + shot.config.grid_shape[1] * shot.config.cell_size
    parked = r.positions[:, top, 1] >= grid_top
    assert parked[-1] and np.all(r.velocities[parked, top] == 0.0)
    assert np.all(r.positions[parked, top] == r.positions[-1, top])  # where it left
    assert np.all(np.isfinite(r.pressures)) and out > 0
    # the rest of the fluid stays in the tank
    others = np.arange(shot.config.n_fluid) != top
    assert np.all(r.positions[-1, : shot.config.n_fluid, 1][others] < hi)


def test_more_escaped_fluid_than_the_limit_stops_the_run_and_keeps_frames(tmp_path):
    bad, _ = _shot_up(0.0)
    with (
        pytest.raises(jaxmps.SimulationError, match="more particles left the domain"),
        pytest.warns(UserWarning, match="Courant"),
    ):
        jaxmps.simulate(bad, 0.4, progress=False, save_every=20, out=tmp_path)
    with h5py.File(tmp_path / "result.h5", "r") as f:
        assert f["frames/time"].shape[0] >= 1
        assert f.attrs["status"].startswith("error")


def test_time_step_past_courant_limit_is_refused():
    s = scenes.dam_break(l0=0.146 / 8)
    with pytest.raises(ValueError, match="Courant"):
        jaxmps.simulate(s, 0.1, dt=10 * float(s.params.dt), progress=False)


@pytest.mark.parametrize("per_column", [14, 16])
def test_float32_scene_default_time_step_passes_its_own_courant_check(per_column):
    """The default dt sits on the Courant limit; rounded to float32 it may lie an ulp past
    it, which must not refuse the scene's own step. A step 1e-4 past it still is refused."""
    s = scenes.dam_break(l0=0.146 / per_column, dtype="float32")
    timestep.check_time_step(s.config, s.params, s.meta["u_ref"])
    past = s.params.replace(dt=s.params.dt * (1 + 1e-4))
    with pytest.raises(ValueError, match="Courant"):
        timestep.check_time_step(s.config, past, s.meta["u_ref"])


def test_time_step_past_viscous_limit_is_refused():
    s = scenes.hydrostatic(l0=0.02, nu=1.0, settle=0)
    with pytest.raises(ValueError, match="viscosity"):
        jaxmps.simulate(s, 0.1, dt=1e-3, progress=False)


def test_hdf5_round_trip(tmp_path):
    s = scenes.hydrostatic(width=0.1, depth=0.1, l0=0.02, settle=0)
    r = jaxmps.simulate(s, 0.02, progress=False, save_every=4, out=tmp_path)
    back = io.load(tmp_path / "result.h5")
    np.testing.assert_array_equal(back.positions, r.positions)
    np.testing.assert_array_equal(back.pressures, r.pressures)
    np.testing.assert_array_equal(back.kinds, s.kinds)
    assert back.config["n_fluid"] == s.config.n_fluid
    assert len(back.diagnostics["cg_iterations"]) == r.summary["steps"]
    assert back.positions.shape == (len(back.times), s.config.n_total, 2)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(width=-0.1), "column width must be > 0"),
        (dict(width=0.3, height=0.3, tank_width=0.2, tank_height=0.5), "wider than the tank"),
        (dict(width=0.1, height=0.7, tank_width=0.5, tank_height=0.5), "higher than the tank"),
        (dict(l0=0.013), "whole number of particle spacings"),
        (dict(l0=0.1), "too large"),
        (dict(l0=0.0), "l0 must be > 0"),
    ],
)
def test_invalid_geometry_is_explained(kwargs, message):
    with pytest.raises(ValueError, match=message):
        scenes.dam_break(**kwargs)
