"""Wall topology and the Neumann wall condition."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.core import boundary, neighbors, operators, pressure
from jaxmps.core.motion import Sway
from jaxmps.core.state import as_motion_arrays
from jaxmps.core.step import _divergence_velocity


def test_wall_topology_owners_and_normals():
    s = scenes.hydrostatic(width=0.2, depth=0.1, l0=0.02, settle=0)
    c = s.config
    x = np.asarray(s.state.position)
    wall, dummy = x[c.n_fluid : c.n_active], x[c.n_active :]
    owner = c.dummy_owner.array
    # every dummy belongs to its nearest wall particle
    d2 = ((dummy[:, None] - wall[None]) ** 2).sum(-1)
    np.testing.assert_array_equal(owner - c.n_fluid, d2.argmin(1))
    # and the owner's dummy list contains it
    table = c.wall_dummies.array
    for d, w in enumerate(owner):
        assert c.n_active + d in table[w - c.n_fluid]
    normals = np.asarray(s.meta["wall_normals"])
    bottom = (np.abs(wall[:, 1] + 0.01) < 1e-9) & (wall[:, 0] > 0) & (wall[:, 0] < 0.2)
    left = (np.abs(wall[:, 0] + 0.01) < 1e-9) & (wall[:, 1] > 0)
    np.testing.assert_allclose(normals[bottom], [[0.0, -1.0]] * bottom.sum(), atol=1e-12)
    np.testing.assert_allclose(normals[left], [[-1.0, 0.0]] * left.sum(), atol=1e-12)


def test_dummy_pressure_follows_hydrostatic_balance():
    s = scenes.hydrostatic(width=0.2, depth=0.1, l0=0.02, wall_condition="neumann", settle=0)
    c = s.config
    x = s.state.position
    q = 1000 * 9.81 * (0.1 - x[: c.n_active, 1])  # hydrostatic field on fluid and walls
    p = boundary.full_pressure(c, q, boundary.dummy_offsets(c, s.params, x))
    np.testing.assert_allclose(
        p[c.n_active :], 1000 * 9.81 * (0.1 - x[c.n_active :, 1]), rtol=1e-12
    )


def _neumann_system(jit_step, steps=30, **options):
    s = scenes.dam_break(l0=0.146 / 8, wall_condition="neumann", **options)
    c, params, state = s.config, s.params, s.state
    for _ in range(steps):
        state, diag = jit_step(c, params, state)
    assert int(diag.flags) == 0
    x = state.position
    table, _ = neighbors.build(c, x)
    pairs = operators.pairs(c, x, table)
    n = operators.number_density(pairs)
    surface = n < c.method.surface_beta * c.n0
    offsets = boundary.dummy_offsets(c, params, x)
    wall_force = params.rho * boundary.wall_body_force(params, x[c.n_fluid : c.n_active])
    couplings = boundary.neumann_couplings(c, pairs, x, offsets, wall_force)
    src = pressure.density_source(c, params, n)
    return c, pressure.assemble(c, params, pairs, surface, src, couplings, position=x)


@pytest.mark.parametrize("laplacian", ["standard", "hl"])
def test_neumann_operator_is_symmetric_positive_definite(jit_step, laplacian):
    _, sysm = _neumann_system(jit_step, laplacian=laplacian)
    n = sysm.rhs.shape[0]
    a = np.asarray(jax.vmap(lambda e: pressure.apply(sysm, e))(jnp.eye(n))).T
    np.testing.assert_allclose(a, a.T, rtol=0, atol=1e-10 * np.abs(a).max())
    assert np.linalg.eigvalsh(a).min() > 0


def test_neumann_wall_pressure_at_rest_is_hydrostatic():
    s = scenes.hydrostatic(width=0.2, depth=0.2, l0=0.02, wall_condition="neumann")
    r = jaxmps.simulate(s, 0.3, progress=False)
    c = s.config
    x = r.positions[-1]
    kinds = r.kinds
    late = r.times >= 0.15
    bottom = (kinds == jaxmps.WALL) & (np.abs(x[:, 1] + 0.01) < 1e-9)
    bottom &= (x[:, 0] > 0.04) & (x[:, 0] < 0.16)
    # the wall particle sits l0/2 below the floor; the p = 0 surface l0/2 below the water line
    expected = 1000 * 9.81 * (0.2 - c.l0 / 2 + c.l0 / 2)
    measured = r.pressures[late][:, bottom].mean()
    assert measured == pytest.approx(expected, rel=0.05)


def _lattice_at_rest(**options):
    s = scenes.hydrostatic(width=0.2, depth=0.1, l0=0.01, **options, settle=0)
    c, x = s.config, s.state.position
    table, _ = neighbors.build(c, x)
    return s, c, x, table


@pytest.mark.parametrize("laplacian", ["standard", "hl"])
def test_neumann_ppe_without_source_is_hydrostatic_at_rest(laplacian):
    """With no source the Neumann PPE's solution is the field of its wall condition: slope
    -rho g, and p = rho g (h - y) within half a spacing of the water line h (the surface
    particles, p = 0, sit l0/2 below it), with either Laplacian."""
    s, c, x, table = _lattice_at_rest(wall_condition="neumann", laplacian=laplacian)
    params = s.params
    pairs = operators.pairs(c, x, table)
    n = operators.number_density(operators.pairs(c, x, table, near=True))
    surface = n < c.method.surface_beta * c.n0
    offsets = boundary.dummy_offsets(c, params, x)
    wall_force = params.rho * boundary.wall_body_force(params, x[c.n_fluid : c.n_active])
    couplings = boundary.neumann_couplings(c, pairs, x, offsets, wall_force)
    system = pressure.assemble(c, params, pairs, surface, jnp.zeros(c.n_active), couplings, x)
    p, info = pressure.solve(c, system, jnp.zeros(c.n_active))
    assert float(info.residual) < 1e-6
    rho_g, h = 1000 * 9.81, 0.1
    active = np.asarray(x[: c.n_active])
    q = np.asarray(p)
    deep = active[:, 1] < h - 3 * c.l0  # fluid and wall rows whose supports miss nothing above
    slope = np.polyfit(active[deep, 1], q[deep], 1)[0]
    assert slope == pytest.approx(-rho_g, rel=2e-3)
    error = q[deep] - rho_g * (h - active[deep, 1])
    assert np.abs(error).max() < 0.5 * rho_g * c.l0


@pytest.mark.parametrize("motion", [None, "sway"])
def test_divergence_source_vanishes_for_fluid_at_rest_in_the_tank(motion):
    """Fluid at rest in the tank frame: u* = dt f, and the tank particles' own prediction
    is dt f too, so the mixed source's divergence is zero next to the walls as inside."""
    s, c, x, table = _lattice_at_rest()
    params, state, nf = s.params, s.state.replace(time=jnp.asarray(0.3)), c.n_fluid
    if motion == "sway":  # the tank accelerates sideways: f = g - X''(t)
        params = params.replace(motion=as_motion_arrays(Sway(0.01, 2 * np.pi), "float64"))
    f = boundary.wall_body_force(params, x[:nf], state.time)
    u_star = state.velocity.at[:nf].set(params.dt * f)
    u = _divergence_velocity(c, params, state, u_star)
    div = operators.divergence(c, operators.pairs(c, x, table, near=True), u)
    assert float(jnp.abs(div[:nf]).max()) * float(params.dt) < 1e-12
    # walls held at rest would see the whole fluid pressing into the floor
    div_rest = operators.divergence(c, operators.pairs(c, x, table, near=True), u_star)
    assert float(jnp.abs(div_rest[:nf]).max()) * float(params.dt) > 1e-6
    # the higher-order source's density rate sees the same velocities
    rate = operators.density_rate(c, operators.pairs(c, x, table, near=True), u)
    assert float(jnp.abs(rate[:nf]).max()) * float(params.dt) < 1e-12 * c.n0
