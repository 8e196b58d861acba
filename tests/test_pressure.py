"""The PPE operator is symmetric positive definite and the solve is converged and correct."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import scenes
from jaxmps.core import flags, kernels, neighbors, operators, pressure
from jaxmps.core.config import Method
from jaxmps.core.flags import Flag


@pytest.fixture(scope="module")
def system(jit_step):
    return classic_system(jit_step)


def classic_system(jit_step, **options):
    """(config, params, PPE, state) of a collapsing dam break at a/8 after 40 steps (sun)."""
    s = scenes.dam_break(l0=0.146 / 8, **{"method": "sun", **options})
    c, params, state = s.config, s.params, s.state
    for _ in range(40):  # a real, disordered configuration: the column is collapsing
        state, diag = jit_step(c, params, state)
    assert int(diag.flags) == 0
    table, _ = neighbors.build(c, state.position)
    pairs = operators.pairs(c, state.position, table)
    n = operators.number_density(pairs)
    surface = n < c.method.surface_beta * c.n0
    assert 0 < int(surface.sum()) < c.n_active
    src = pressure.density_source(c, params, n)
    sysm = pressure.assemble(c, params, pairs, surface, src, position=state.position)
    return c, params, sysm, state


def _dense(sysm):
    n = sysm.rhs.shape[0]
    return np.asarray(jax.vmap(lambda e: pressure.apply(sysm, e))(jnp.eye(n))).T


def test_operator_is_symmetric(system):
    _, _, sysm, _ = system
    rng = np.random.default_rng(0)
    x, y = (jnp.asarray(rng.normal(size=sysm.rhs.shape)) for _ in range(2))
    ax_y = float(jnp.vdot(pressure.apply(sysm, x), y))
    x_ay = float(jnp.vdot(x, pressure.apply(sysm, y)))
    assert abs(ax_y - x_ay) <= 1e-12 * abs(ax_y)
    a = _dense(sysm)
    np.testing.assert_allclose(a, a.T, rtol=0, atol=1e-10 * np.abs(a).max())


def test_operator_is_positive_definite(system):
    _, _, sysm, _ = system
    eig = np.linalg.eigvalsh(_dense(sysm))
    assert eig.min() > 0


def test_pcg_solution_matches_dense_solve_and_reports_convergence(system):
    c, _, sysm, state = system
    p, info = pressure.solve(c, sysm, state.pressure[: c.n_active])
    exact = np.linalg.solve(_dense(sysm), np.asarray(sysm.rhs))
    np.testing.assert_allclose(p, exact, rtol=1e-6, atol=1e-6 * np.abs(exact).max())
    assert float(info.residual) <= c.tolerance
    assert 0 < int(info.iterations) < c.ppe.cg_maxiter
    assert np.all(np.asarray(p)[np.asarray(sysm.dirichlet)] == 0)


def test_implicit_gradient_through_solve(system):
    c, params, sysm, _ = system
    check_implicit_gradient(c, params, sysm)


def check_implicit_gradient(c, params, sysm):
    """b is proportional to gamma and A does not depend on it: d(sum p)/d gamma = sum p / gamma."""

    def total(gamma):
        b = sysm.rhs * (gamma / params.gamma)
        p, _ = pressure.solve(c, sysm._replace(rhs=b), jnp.zeros_like(b))
        return jnp.sum(p)

    g = jax.grad(total)(params.gamma)
    assert float(g) == pytest.approx(float(total(params.gamma) / params.gamma), rel=1e-6)


@pytest.mark.parametrize("method", ["classic", "sun"])
def test_packed_ppe_rows_and_near_table_leave_the_step_unchanged(jit_step, method):
    """Packing the PPE couplings into ppe_neighbors columns (fewer than K) is a relabelling of
    the same matrix, and the passes at re_density see the same neighbours in the near table
    (near_neighbors columns) as in the whole table, where the rest have zero weight: the same
    CG iterations and the same states, to rounding."""
    s = scenes.dam_break(l0=0.146 / 8, method=method)
    c = s.config
    assert c.ppe_columns < c.capacity.max_neighbors and c.near_columns < c.capacity.max_neighbors
    states = {}
    full = c.replace(ppe_neighbors=None, near_neighbors=None)
    for name, config in (("packed", c), ("full", full)):
        state, iters = s.state, []
        for _ in range(5):
            state, diag = jit_step(config, s.params, state)
            iters.append(int(diag.cg_iterations))
            assert int(diag.flags) == 0
            assert int(diag.ppe_neighbors) <= c.ppe_columns
            assert int(diag.near_neighbors) <= c.near_columns
        states[name] = (state, iters)
    (packed, it_packed), (full, it_full) = states["packed"], states["full"]
    assert it_packed == it_full
    np.testing.assert_allclose(packed.position, full.position, rtol=0, atol=1e-13)
    p_scale = float(jnp.max(full.pressure))
    np.testing.assert_allclose(packed.pressure, full.pressure, rtol=0, atol=1e-9 * p_scale)


def test_ppe_row_overflow_is_flagged(jit_step):
    s = scenes.dam_break(l0=0.146 / 8)
    _, diag = jit_step(s.config.replace(ppe_neighbors=10), s.params, s.state)
    assert int(diag.ppe_neighbors) > 10
    assert int(diag.flags) & Flag.PPE_OVERFLOW
    assert "ppe_neighbors" in " ".join(flags.describe(int(diag.flags)))
    with pytest.raises(ValueError, match="ppe_neighbors"):
        s.config.replace(ppe_neighbors=0)


def test_rollout_starts_each_solve_from_the_last_two_solutions(jit_step):
    """A rollout starts CG from 2 p^n - p^(n-1) of the unclipped solutions it carries; a lone
    step only has the state's clipped pressure. Early in the a/8 classic dam break the
    rollout needs fewer CG iterations per step (measured 26 against 28) for the same flow."""
    from jaxmps.driver.rollout import run_steps

    s = scenes.dam_break(l0=0.146 / 8, method="classic")
    final, diag = run_steps(s.config, s.params, s.state, 15)
    state, alone = s.state, []
    for _ in range(15):
        state, d = jit_step(s.config, s.params, state)
        alone.append(int(d.cg_iterations))
    carried = np.asarray(diag.cg_iterations)
    assert carried[0] == alone[0]  # the same first start
    assert np.mean(carried[2:]) <= np.mean(alone[2:]) - 1
    scale = np.max(np.abs(np.asarray(final.pressure)))
    np.testing.assert_allclose(final.pressure, state.pressure, atol=1e-6 * scale)


def _block(**overrides):
    """A 16 x 10 fluid lattice (fluid only), its pairs and its top row."""
    from jaxmps.scenes._build import fluid_block

    l0 = 0.1
    return _lattice(fluid_block(0.0, 0.0, 16, 10, l0), l0, **overrides)


def _lattice(x, l0, **overrides):
    """(config, positions, x, pairs, top row) of the fluid particles x (fluid only)."""
    from conftest import fluid_only_config

    c = fluid_only_config(x, l0, max_neighbors=60, row_capacity=60, **overrides)
    pos = jnp.asarray(x)
    table, stats = neighbors.build(c, pos)
    assert int(stats.flags) == 0
    top = np.isclose(x[:, 1], x[:, 1].max())
    return c, pos, x, operators.pairs(c, pos, table), top


def test_given_dirichlet_values_hold_and_a_constant_is_harmonic():
    # zero source, the top row held at p = c: the solution is p = c everywhere
    c, pos, _, pairs, top = _block(compressibility=0.0)
    params = scenes.hydrostatic(width=0.4, depth=0.2, l0=0.05, settle=0).params
    given = jnp.where(jnp.asarray(top), 1234.5, 0.0)
    sysm = pressure.assemble(
        c, params, pairs, jnp.asarray(top), jnp.zeros(c.n_active), dirichlet_value=given
    )
    p, info = pressure.solve(c, sysm, jnp.zeros(c.n_active))
    np.testing.assert_allclose(np.asarray(p), 1234.5, rtol=1e-7)
    a = _dense(sysm)
    np.testing.assert_allclose(a, a.T, rtol=0, atol=1e-12 * np.abs(a).max())


def test_extrapolated_surface_pressure_is_half_a_spacing_of_the_hydrostatic_field():
    # p = rho g (y_top + l0/2 - y), gradient-corrected: the top row gets rho g l0/2
    c, pos, x, pairs, top = _block(gradient_correction=True, free_surface="extrapolated")
    rho_g, l0 = 1000.0 * 9.81, c.l0
    p = rho_g * (x[:, 1].max() + l0 / 2 - x[:, 1])
    value = np.asarray(pressure.surface_pressure(c, pairs, jnp.asarray(top), jnp.asarray(p)))
    inner = top & (x[:, 0] > 2 * l0) & (x[:, 0] < x[:, 0].max() - 2 * l0)
    np.testing.assert_allclose(value[inner], rho_g * l0 / 2, rtol=1e-10)
    assert np.all(value[~top] == 0.0)
    assert np.all(value >= 0.0)


def test_half_space_moment_is_the_missing_supports_first_moment():
    # M(0) = integral over the upper half disc of (re/r - 1) y dA = re^3/3; M(re) = 0
    depths, moments = kernels.half_space_moment(2.1)
    assert moments[0] == pytest.approx(2.1**3 / 3, rel=1e-6)
    assert moments[-1] == 0.0 and np.all(np.diff(moments) < 0)


def test_moment_depth_keeps_a_flat_row_and_sinks_a_particle_under_a_gap():
    # p = rho g (y_top + l0/2 - y): the flat top row still gets rho g l0/2; the particle
    # under a gap of the top row, whose support is less one-sided, sits deeper than l0/2
    # but not below its depth under the unbroken rows (1.5 l0)
    c, pos, x, pairs, top = _block(gradient_correction=True, free_surface="extrapolated")
    rho_g, l0 = 1000.0 * 9.81, c.l0
    column = np.sort(x[top, 0])[8]
    x = x[~(top & np.isclose(x[:, 0], column))]
    c, pos, x, pairs, top = _lattice(x, l0, gradient_correction=True, free_surface="extrapolated")
    p = jnp.asarray(rho_g * (x[:, 1].max() + l0 / 2 - x[:, 1]))
    under = np.isclose(x[:, 0], column) & np.isclose(x[:, 1], x[:, 1].max() - l0)
    flagged = jnp.asarray(top | under)
    half = np.asarray(pressure.surface_pressure(c, pairs, flagged, p))
    moment = c.replace(surface_depth="moment")
    deep = np.asarray(pressure.surface_pressure(moment, pairs, flagged, p))
    flat = top & (np.abs(x[:, 0] - column) > 3 * l0) & (x[:, 0] > 2 * l0)
    flat &= x[:, 0] < x[:, 0].max() - 2 * l0
    np.testing.assert_allclose(deep[flat], rho_g * l0 / 2, rtol=1e-6)
    depth = 0.5 * l0 * deep[under][0] / half[under][0]
    assert 0.75 * l0 < depth < 1.5 * l0
    assert deep[under][0] < rho_g * 1.5 * l0


def test_moment_depth_is_refused_without_the_extrapolated_surface():
    with pytest.raises(ValueError, match="surface_depth"):
        Method(surface_depth="moment")
    with pytest.raises(ValueError, match="surface_depth"):
        Method(surface_depth="deep", free_surface="extrapolated")


def test_surface_weight_grows_across_the_band_below_each_threshold():
    # w = 0.1: the top row (n ~ 0.68 n0) passes beta by more than w (a Dirichlet row); a
    # flagged particle w/2 past beta is halfway; unflagged rows and interior stay at 0
    c, pos, x, pairs, top = _block(surface_blend=0.1)
    n = np.array(operators.number_density(pairs))
    assert np.all(n[top] < (c.method.surface_beta - 0.1) * c.n0)
    inner = np.flatnonzero(~top)[40]
    n[inner] = (c.method.surface_beta - 0.05) * c.n0
    flagged = top.copy()
    flagged[inner] = True
    s = np.asarray(pressure.surface_weight(c, pairs, jnp.asarray(n), jnp.asarray(flagged)))
    np.testing.assert_allclose(s[top], 1.0)
    assert s[inner] == pytest.approx(0.5, rel=1e-9)
    rest = ~flagged
    assert np.all(s[rest] == 0.0)
    # the neighbour-distribution test's margin: a top-row particle lifted to n0 by a
    # lateral squeeze still passes a = 0.5 by |m|/m_s - a ~ 0.5, more than w
    c2 = c.replace(surface_asymmetry=0.5)
    squeezed = np.flatnonzero(top)[8]
    n[squeezed] = 0.99 * c.n0
    s2 = np.asarray(pressure.surface_weight(c2, pairs, jnp.asarray(n), jnp.asarray(flagged)))
    assert s2[squeezed] == 1.0 and s2[inner] == pytest.approx(0.5, rel=1e-9)


def test_a_blended_row_goes_continuously_from_its_ppe_row_to_its_dirichlet_value():
    # zero source, the top row held at 1234.5, one interior particle held towards 0 by
    # the weight s: s = 0 leaves the harmonic constant; its pressure falls monotonically
    # with s, to its target as s -> 1, and the system stays symmetric positive definite
    c, pos, x, pairs, top = _block(compressibility=0.0, surface_blend=0.1)
    params = scenes.hydrostatic(width=0.4, depth=0.2, l0=0.05, settle=0).params
    given = jnp.where(jnp.asarray(top), 1234.5, 0.0)
    held = np.flatnonzero(~top)[40]
    values = []
    for weight in (0.0, 0.25, 0.5, 0.75, 1.0 - 1e-9):
        blend = jnp.where(jnp.asarray(top), 1.0, 0.0).at[held].set(weight)
        sysm = pressure.assemble(
            c,
            params,
            pairs,
            blend >= 1.0,
            jnp.zeros(c.n_active),
            dirichlet_value=given,
            blend=blend,
        )
        p, info = pressure.solve(c, sysm, jnp.zeros(c.n_active))
        assert float(info.residual) < 1e-7
        values.append(float(p[held]))
        a = _dense(sysm)
        np.testing.assert_allclose(a, a.T, rtol=0, atol=1e-12 * np.abs(a).max())
        assert np.linalg.eigvalsh(a).min() > 0
    assert values[0] == pytest.approx(1234.5, rel=1e-7)
    assert np.all(np.diff(values) < 0)
    assert abs(values[-1]) < 1e-5 * 1234.5


def test_surface_blend_is_refused_out_of_range_and_with_the_ghost_surface():
    with pytest.raises(ValueError, match="surface_blend"):
        Method(surface_blend=1.0)
    with pytest.raises(ValueError, match="surface_blend"):
        Method(surface_blend=0.1, free_surface="ghost")


def test_error_compensating_source_acts_only_on_the_density_error():
    # Khayyer & Gotoh (2011): ECS = HS where n^k = n0 and Dn/Dt^k = 0; where the water is
    # compressed and compressing it raises the source, where it is dilated and dilating it
    # lowers it, and a particle recovering (compressed, expanding) gets less than either term
    s = scenes.hydrostatic(width=0.2, depth=0.1, l0=0.02, source="ecs", settle=0)
    c, params = s.config, s.params
    n0, scale = c.n0, params.rho / (c.n0 * params.dt)
    rate_star = jnp.asarray([0.3, 0.3, 0.3, 0.3]) * n0
    rate = jnp.asarray([0.0, 2.0, -2.0, -2.0]) * n0
    n = jnp.asarray([1.0, 1.02, 0.98, 1.02]) * n0
    hs = np.asarray(pressure.hs_source(c, params, rate_star))
    ecs = np.asarray(pressure.ecs_source(c, params, rate_star, rate, n))
    assert ecs[0] == pytest.approx(hs[0], rel=1e-14)
    assert ecs[1] > hs[1] and ecs[2] < hs[2]
    dt = float(params.dt)
    for i in range(4):  # alpha rate and beta (n - n0)/dt, by hand
        alpha, beta = abs(n[i] / n0 - 1), abs(dt * rate[i] / n0)
        expected = scale * (rate_star[i] + alpha * rate[i] + beta * (n[i] - n0) / dt)
        assert ecs[i] == pytest.approx(float(expected), rel=1e-12)
