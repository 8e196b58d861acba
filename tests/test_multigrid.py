"""The multigrid preconditioner is a fixed SPD operator, and it cuts the CG iterations without
changing the solution."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps.core import multigrid, pressure
from tests.test_boundary import _neumann_system
from tests.test_pressure import check_implicit_gradient, classic_system


def _dense(fn, n):
    return np.asarray(jax.vmap(fn)(jnp.eye(n))).T


@pytest.fixture(scope="module")
def classic(jit_step):
    c, params, sysm, _ = classic_system(jit_step, preconditioner="multigrid")
    return c, sysm, params


@pytest.fixture(scope="module")
def neumann(jit_step):
    return _neumann_system(jit_step, preconditioner="multigrid")


def test_coarsening_is_the_galerkin_product():
    """coarsen(S) equals P^T S P with the 2 x 2 piecewise-constant P, on a random stencil."""
    rng = np.random.default_rng(1)
    ny, nx = 5, 7
    k = multigrid.STENCIL
    s = jnp.asarray(rng.normal(size=(k, k, ny, nx)))
    fine = _dense(lambda e: multigrid.grid_apply(s, e.reshape(ny, nx)).ravel(), ny * nx)
    cy, cx = -(-ny // 2), -(-nx // 2)
    p = np.zeros((ny * nx, cy * cx))
    for y in range(ny):
        for x in range(nx):
            p[y * nx + x, (y // 2) * cx + x // 2] = 1.0
    coarse = multigrid.coarsen(s, (cy, cx))
    got = _dense(lambda e: multigrid.grid_apply(coarse, e.reshape(cy, cx)).ravel(), cy * cx)
    np.testing.assert_allclose(got, p.T @ fine @ p, atol=1e-12)


def test_spd_inverse_matches_lapack_on_the_coarsest_levels(classic, neumann):
    """The Gauss-Jordan inverse of the coarsest level equals LAPACK's, on the coarsest levels
    of both test systems and on an ill-conditioned random SPD matrix (cond ~1e8)."""
    for config, system in ((classic[0], classic[1]), (neumann[0], neumann[1])):
        h = multigrid.build(config, system)
        dense = np.asarray(multigrid._dense(h.stencils[-1]))
        np.testing.assert_allclose(
            np.asarray(h.coarsest_inverse) @ dense, np.eye(dense.shape[0]), atol=1e-9
        )
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(40, 40)))
    a = q @ np.diag(np.logspace(-8, 0, 40)) @ q.T
    got = np.asarray(jax.jit(multigrid.spd_inverse)(jnp.asarray(a)))
    want = np.linalg.inv(a)
    assert np.max(np.abs(got - want)) / np.max(np.abs(want)) < 1e-6


@pytest.mark.parametrize("kind", ["classic", "neumann"])
def test_vcycle_is_symmetric_positive_definite(kind, classic, neumann):
    c, sysm = classic[:2] if kind == "classic" else neumann
    assert c.multigrid and sysm.cell is not None
    n = sysm.rhs.shape[0]
    m = _dense(pressure.preconditioner(c, sysm), n)
    np.testing.assert_allclose(m, m.T, atol=1e-9 * np.abs(m).max())
    assert np.linalg.eigvalsh(0.5 * (m + m.T)).min() > 0
    assert len(multigrid.grid_shapes(c)) >= 2  # a real hierarchy, not just a dense solve


@pytest.mark.parametrize("kind", ["classic", "neumann"])
def test_multigrid_cg_same_solution_fewer_iterations(kind, classic, neumann):
    c, sysm = classic[:2] if kind == "classic" else neumann
    zero = jnp.zeros_like(sysm.rhs)
    p_mg, info_mg = pressure.solve(c, sysm, zero)
    p_j, info_j = pressure.solve(c.replace(preconditioner="jacobi"), sysm._replace(cell=None), zero)
    scale = float(jnp.max(jnp.abs(p_j)))
    np.testing.assert_allclose(p_mg, p_j, atol=1e-6 * scale)
    assert float(info_mg.residual) <= c.tolerance
    assert int(info_mg.iterations) < 0.6 * int(info_j.iterations)


def test_implicit_gradient_through_the_multigrid_solve(classic):
    """The adjoint solve runs the same multigrid-preconditioned CG."""
    c, sysm, params = classic
    check_implicit_gradient(c, params, sysm)


def test_auto_picks_multigrid_only_for_large_scenes():
    from jaxmps import scenes

    small = scenes.dam_break(l0=0.146 / 8).config
    assert small.ppe.preconditioner == "auto" and not small.multigrid
    assert small.replace(preconditioner="multigrid").multigrid
    with pytest.raises(ValueError, match="preconditioner"):
        small.replace(preconditioner="ilu")


def test_overcorrection_keeps_the_solution_and_cuts_iterations():
    """alpha = Config.mg_overcorrection scales the coarse corrections. On the PPE of a dam-break
    column at a/30 (1,800 fluid particles, three grid levels) with a random right-hand side,
    the default alpha = 1.6 reaches the same solution as the plain Galerkin correction
    (alpha = 1) in at least 15 % fewer CG iterations (the V-cycle stays SPD: test above)."""
    from jaxmps import scenes
    from jaxmps.core import neighbors, operators

    s = scenes.dam_break(l0=0.146 / 30, preconditioner="multigrid")
    c, x = s.config, s.state.position
    assert c.ppe.mg_overcorrection > 1 and len(multigrid.grid_shapes(c)) >= 3
    table, _ = neighbors.build(c, x)
    pairs = operators.pairs(c, x, table)
    surface = operators.number_density(pairs) < c.method.surface_beta * c.n0
    rhs = jnp.asarray(np.random.default_rng(5).normal(size=c.n_active))
    sysm = pressure.assemble(c, s.params, pairs, surface, rhs, position=x)
    zero = jnp.zeros_like(sysm.rhs)
    p_over, info_over = jax.jit(pressure.solve, static_argnums=0)(c, sysm, zero)
    plain = c.replace(mg_overcorrection=1.0)
    p_plain, info_plain = jax.jit(pressure.solve, static_argnums=0)(plain, sysm, zero)
    scale = float(jnp.max(jnp.abs(p_plain)))
    np.testing.assert_allclose(p_over, p_plain, atol=1e-6 * scale)
    assert float(info_over.residual) <= c.tolerance
    assert int(info_over.iterations) <= 0.85 * int(info_plain.iterations), (
        int(info_over.iterations),
        int(info_plain.iterations),
    )
    with pytest.raises(ValueError, match="mg_overcorrection"):
        c.replace(mg_overcorrection=0.0)


def test_an_earlier_systems_preconditioner_solves_the_new_system(classic):
    """A preconditioner built from another system (here: the couplings 10 % weaker, the same
    unknowns) is still a fixed SPD operator: CG reaches the new system's solution."""
    c, sysm, _ = classic
    earlier = pressure.build_preconditioner(c, sysm._replace(weight=0.9 * sysm.weight))
    zero = jnp.zeros_like(sysm.rhs)
    p_fresh, _ = pressure.solve(c, sysm, zero)
    p_reused, info = pressure.solve(c, sysm, zero, earlier)
    assert float(info.residual) <= c.tolerance
    scale = float(jnp.max(jnp.abs(p_fresh)))
    np.testing.assert_allclose(p_reused, p_fresh, atol=1e-6 * scale)
    np.testing.assert_allclose(pressure.apply(sysm, p_reused), sysm.rhs, atol=1e-6 * scale)


def test_preconditioner_is_rebuilt_when_the_surface_changes_or_it_is_old(classic):
    """The step keeps the carried preconditioner only while it has served fewer
    than mg_reuse solves and its Dirichlet rows are the system's."""
    from jaxmps.core.state import State
    from jaxmps.core.step import _preconditioner, first_solver

    c, sysm, _ = classic
    c = c.replace(mg_reuse=3)
    solver = first_solver(c, State(None, None, jnp.zeros(c.n_total), None, None))
    built, solver = _preconditioner(c, sysm, solver)  # the first solve builds
    assert int(solver.age) == 1 and np.array_equal(built.system.weight, sysm.weight)
    moved = sysm._replace(weight=0.9 * sysm.weight)
    built, solver = _preconditioner(c, moved, solver)  # same surface: kept
    assert int(solver.age) == 2 and np.array_equal(built.system.weight, sysm.weight)
    free = int(np.flatnonzero(~np.asarray(sysm.dirichlet))[0])
    wet = moved._replace(dirichlet=moved.dirichlet.at[free].set(True))
    rebuilt, fresh = _preconditioner(c, wet, solver)  # a new surface row: rebuilt
    assert int(fresh.age) == 1 and np.array_equal(rebuilt.system.dirichlet, wet.dirichlet)
    _, solver = _preconditioner(c, moved, solver)  # third solve of the same one
    built, solver = _preconditioner(c, moved, solver)  # served mg_reuse = 3: rebuilt
    assert int(solver.age) == 1 and np.array_equal(built.system.weight, moved.weight)


def test_rollout_reusing_the_preconditioner_keeps_the_trajectory():
    """Over 20 steps of a small multigrid dam break, reusing the preconditioner (mg_reuse=10)
    gives the trajectory of a build every step to within the CG tolerance, and reuses it."""
    from jaxmps import scenes
    from jaxmps.driver.rollout import run_steps

    finals, built = [], []
    for reuse in (1, 10):
        s = scenes.dam_break(l0=0.146 / 8, preconditioner="multigrid", mg_reuse=reuse)
        final, diag = run_steps(s.config, s.params, s.state, 20)
        finals.append(np.asarray(final.position))
        built.append(int(np.sum(diag.preconditioner_built)))
        assert int(np.bitwise_or.reduce(np.asarray(diag.flags))) == 0
    assert built[0] == 20 and 2 <= built[1] < 20
    assert np.max(np.abs(finals[1] - finals[0])) < 1e-8 * s.config.l0
