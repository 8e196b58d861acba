"""One semi-implicit MPS step, readable top to bottom.

    1. neighbours of x^n (radius (re + skin) l0), and the near table of those within
       (re_density + skin) l0 that the passes at re_density walk (neighbors.near_table)
    2. explicit part:    u* = u^n + dt (nu <lap u>^n + g),   x* = x^n + dt u*
    3. collision safeguard on approaching pairs closer than collision_distance l0 (switch);
       the table is refreshed again if the collision moved a particle past the skin
    4. number density n* at x*; free surface where n* < beta n0
    5. PPE  A p^{n+1} = b  (pressure.py): density source (Koshizuka & Oka 1996) or mixed
       source (Sun et al.), started from the last two solutions; p clipped at 0 (switch)
    6. correction:       u' = -dt/rho <grad p^{n+1}>*,  u^{n+1} = u* + u',  x^{n+1} = x* + dt u'
       then the dynamic stabilisation of pairs closer than ds_distance l0 (switch, `stabilise`)
    7. particle shifting (switch, shifting.py)

A neighbour table built at positions x_t stays exact while no particle has moved more than
skin/2 from x_t; whenever one has, the search runs again (`lax.cond`, so only when needed).
x_t need not be where the particles are: a search looks ahead along the velocities
(Config.search_lead), so that a particle moving straight crosses its skin/2 ball later.
`rollout_steps` carries the table from step to step (a Verlet list: most steps of a slow flow
search not at all); `step` alone searches at x^n. Only fluid particles move; wall and dummy
particles stay where the scene put them. Each stage runs under a `jax.named_scope` (search,
explicit, collision, star_pairs, source, neumann, assemble, solve, correction, shifting), so
that a profile can be read by stage (experiments/benchmarks/profile_step.py --by scope).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxmps.core import (
    batching,
    boundary,
    fusion,
    neighbors,
    operators,
    pressure,
    probes,
    shifting,
    timestep,
)
from jaxmps.core.config import Config
from jaxmps.core.flags import Flag
from jaxmps.core.neighbors import NeighborTable
from jaxmps.core.operators import Pairs
from jaxmps.core.state import Params, State


class Diagnostics(NamedTuple):
    """Per-step numbers the driver monitors (all scalars)."""

    time: jnp.ndarray
    dt: jnp.ndarray  # the step's size
    u_max: jnp.ndarray
    acceleration: jnp.ndarray  # max over fluid of the larger of |explicit| and |pressure| parts
    courant: jnp.ndarray
    cg_iterations: jnp.ndarray
    cg_residual: jnp.ndarray
    n_surface: jnp.ndarray
    density_max: jnp.ndarray  # max n*/n0 over fluid particles (clustering shows here)
    max_neighbors: jnp.ndarray
    max_row: jnp.ndarray
    ppe_neighbors: jnp.ndarray  # the most couplings of one PPE row (Config.ppe_neighbors)
    near_neighbors: jnp.ndarray  # the most neighbours of one near-table row (near_neighbors)
    rebuilt: jnp.ndarray  # neighbour searches in the step (0: the last table was still exact)
    preconditioner_built: jnp.ndarray  # 1: the step built its multigrid preconditioner, 0: it
    # reused an earlier step's (Config.mg_reuse) or used Jacobi
    max_displacement: jnp.ndarray  # max |x* - x_table| / l0 after the collision step
    flags: jnp.ndarray
    escaped: jnp.ndarray  # fluid particles outside the grid after the step (parked)
    probes: jnp.ndarray  # (P,) values of config.probes after the step


class _Solver(NamedTuple):
    """What a step's PPE solve leaves for the next one: the unclipped solutions of the last
    two steps (active rows) and how many of them are solutions (0 at the start of a rollout,
    where only the state's pressure is known), from which the next solve starts (`_start`);
    with multigrid, the preconditioner and the solves it has served (`_preconditioner`)."""

    last: jnp.ndarray
    previous: jnp.ndarray
    solved: jnp.ndarray
    built: pressure.Preconditioner | None
    age: jnp.ndarray


def first_solver(config: Config, state: State) -> _Solver:
    """Before any solve only the state's pressure is known (clipped at 0 for classic MPS),
    and no preconditioner (a placeholder, built at the first solve)."""
    p = jax.lax.stop_gradient(state.pressure[: config.n_active])
    reused = config.multigrid and config.ppe.mg_reuse > 1
    built = pressure.empty_preconditioner(config, p.dtype) if reused else None
    return _Solver(
        p, p, jnp.asarray(0, jnp.int32), built, jnp.asarray(config.ppe.mg_reuse, jnp.int32)
    )


def _start(solver: _Solver) -> jnp.ndarray:
    """p_0 = 2 p^n - p^(n-1) once two solutions are known, else the last one: the unclipped
    solutions, because the clipped pressure of the state is a poor start (docs/decisions.md)."""
    return jnp.where(solver.solved >= 2, 2.0 * solver.last - solver.previous, solver.last)


def _remember(solver: _Solver, p: jnp.ndarray) -> _Solver:
    """The solver after a solve that gave p (not differentiated: only the start of CG)."""
    return solver._replace(
        last=jax.lax.stop_gradient(p),
        previous=solver.last,
        solved=jnp.minimum(solver.solved + 1, 2),
    )


def _preconditioner(
    config: Config, system: pressure.PPE, solver: _Solver
) -> tuple[pressure.Preconditioner | None, _Solver]:
    """The multigrid preconditioner for `system`: the carried one while it has served fewer
    than Config.mg_reuse solves and its system has the same Dirichlet (free-surface) rows,
    else one built from `system` (`lax.cond`: built only when needed). None with Jacobi."""
    if not config.multigrid:
        return None, solver
    system = jax.lax.stop_gradient(system)
    if config.ppe.mg_reuse == 1:
        return pressure.build_preconditioner(config, system), solver
    fresh = (solver.age >= config.ppe.mg_reuse) | jnp.any(
        system.dirichlet != solver.built.system.dirichlet
    )
    built = batching.cond(
        fresh,
        lambda s, _: pressure.build_preconditioner(config, s),
        lambda _, kept: kept,
        system,
        solver.built,
    )
    age = jnp.where(fresh, 1, solver.age + 1).astype(jnp.int32)
    return built, solver._replace(built=built, age=age)


class _Search(NamedTuple):
    table: NeighborTable
    origin: jnp.ndarray  # positions the table was built at
    flags: jnp.ndarray
    max_count: jnp.ndarray
    max_row: jnp.ndarray
    max_near: jnp.ndarray
    rebuilt: jnp.ndarray


def _max_shift(config: Config, x: jnp.ndarray, ref: jnp.ndarray) -> jnp.ndarray:
    """max_i |x_i - ref_i| / l0 over the fluid in the grid, as the root of the largest square
    (one sqrt, not one per particle; the same value, sqrt being monotone). A parked particle
    has no neighbours to keep exact."""
    nf = config.n_fluid
    d = jnp.where(neighbors.parked(config, x)[:, None], 0.0, x[:nf] - ref[:nf])
    return jnp.sqrt(jnp.max(operators.dot(d, d))) / config.l0


def _ahead(config: Config, x: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Where to search: x_o = x + tau u for the fluid, tau = search_lead (skin/2) l0 / max|u|,
    projected into the cell grid, the box the search's out-of-domain check uses (for x inside
    it the projection only brings x_o nearer to x; x outside stops the run)."""
    nf = config.n_fluid
    u_max = jnp.max(jnp.sqrt(operators.dot(u[:nf], u[:nf])))
    tau = (
        config.search.search_lead
        * 0.5
        * config.search.skin
        * config.l0
        / jnp.where(u_max > 0, u_max, 1.0)
    )
    margin = 1e-4 * config.l0
    lo = jnp.asarray(config.domain_lo, x.dtype)
    hi = lo + config.cell_size * jnp.asarray(config.grid_shape, x.dtype) - margin
    return jax.lax.stop_gradient(x.at[:nf].set(jnp.clip(x[:nf] + tau * u[:nf], lo, hi)))


def _search(config: Config, x: jnp.ndarray, u: jnp.ndarray | None = None) -> _Search:
    """A new table, searched at x or, given the velocities u, ahead of x along them
    (Config.search_lead): exact while every particle stays within skin/2 of where it was
    searched, so a particle moving straight keeps it (1 + search_lead) times as long."""
    with jax.named_scope("search"):
        origin = x if u is None or config.search.search_lead == 0 else _ahead(config, x, u)
        table, stats = neighbors.build(config, origin, actual=x)
    return _Search(
        table, origin, stats.flags, stats.max_count, stats.max_row, stats.max_near, jnp.asarray(1)
    )


def _refresh(config: Config, s: _Search, x: jnp.ndarray, u: jnp.ndarray) -> _Search:
    """The table of s if it is still exact at x, else a new search at (ahead of) x with
    velocities u (stats accumulate)."""

    def again(s, x, u):
        new = _search(config, x, u)
        return new._replace(
            flags=new.flags | s.flags,
            max_count=jnp.maximum(new.max_count, s.max_count),
            max_row=jnp.maximum(new.max_row, s.max_row),
            max_near=jnp.maximum(new.max_near, s.max_near),
            rebuilt=s.rebuilt + 1,
        )

    moved = _max_shift(config, x, s.origin) > 0.5 * config.search.skin
    return batching.cond(moved, again, lambda s, x, u: s, s, x, u)


def _push_pairs(
    config: Config, p: Pairs, position, velocity, dt, radius: float, change
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Velocity changes of the fluid pairs closer than `radius`, along n_ij = r_ij/|r_ij|:
    `change(dist, v_n, share)` (n_fluid, K) is i's part of the pair's relative-velocity change,
    from the distance, the approach speed v_n = (u_i - u_j) . n_ij and i's share
    m_j/(m_i + m_j) of the pair's momentum exchange (1/2 against fluid, 1 against an
    immovable wall or dummy); du_i = -sum_j change n_ij, applied to all pairs at once, and
    positions follow: x_i += dt du_i."""
    nf = config.n_fluid
    idx, dist = p.index[:nf], p.dist[:nf]
    close = (dist > 0) & (dist < radius)
    inv = 1.0 / jnp.where(close, dist, 1.0)
    v_n = -operators.along(p, velocity, nf) * inv
    share = jnp.where(idx < nf, 0.5, 1.0)
    dv = jnp.where(close, change(dist, v_n, share), 0.0)
    du = -operators.sum_along(p, dv * inv)
    return position.at[:nf].add(dt * du), velocity.at[:nf].add(du)


def collide(
    config: Config, p: Pairs, position: jnp.ndarray, velocity: jnp.ndarray, dt
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Pairwise collision safeguard (Koshizuka & Oka; Lee et al. 2011).

    For a fluid particle i and a neighbour j with |r_ij| < alpha l0 approaching each other
    (v_n = (u_i - u_j) . n_ij > 0, n_ij = r_ij/|r_ij|), remove
        du_i = -(1 + e) m_j/(m_i + m_j) v_n n_ij,
    with equal masses for fluid pairs and an immovable (infinite-mass) wall. Applied to all
    pairs at once; positions follow: x_i += dt du_i.
    """
    e = config.method.collision_restitution

    def impulse(dist, v_n, share):
        return jnp.where(v_n > 0, (1.0 + e) * share * v_n, 0.0)

    radius = config.method.collision_distance * config.l0
    return _push_pairs(config, p, position, velocity, dt, radius, impulse)


def stabilise(
    config: Config, p: Pairs, position: jnp.ndarray, velocity: jnp.ndarray, dt
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Dynamic stabilisation, after the DS of Tsuruta, Khayyer & Gotoh (2013, Comput. Fluids
    82:158): a momentum-conserving repulsion of close pairs from the relative velocity that
    restores their distance, here applied as a velocity correction.

    A pair i, j closer than d_DS = ds_distance l0 is given the relative velocity along
    n_ij = r_ij/|r_ij| that restores |r_ij| = d_DS within one step,
        du_ij = (d_DS - |r_ij|)/dt,
    less the separation velocity it already has, (u_j - u_i) . n_ij (nothing if that
    suffices). By the pair's momentum conservation, i takes the share m_j/(m_i + m_j) of it
    (1/2 against fluid, all of it against an immovable wall or dummy):
        du_i = -sum_j m_j/(m_i + m_j) max(0, du_ij - (u_j - u_i) . n_ij) n_ij,
    applied to all pairs at once; positions follow, x_i += dt du_i. Unlike the collision
    safeguard it acts on pairs at rest too, and its repulsion comes from the distance
    itself: the paper's stabilising force in place of the minimum-pressure repulsion.
    """
    target = config.method.ds_distance * config.l0

    def deficit(dist, v_n, share):  # v_n = -(separation velocity)
        return share * jnp.maximum((target - dist) / dt + v_n, 0.0)

    return _push_pairs(config, p, position, velocity, dt, target, deficit)


def artificial_viscosity(
    config: Config, params: Params, p: Pairs, velocity: jnp.ndarray
) -> jnp.ndarray:
    """The acceleration (n_fluid, d) of a pairwise artificial viscosity after Monaghan (1992,
    Annu. Rev. Astron. Astrophys. 30:543, eq. 4.1-4.2, beta = 0), in MPS form.

    For a fluid particle i and a neighbour j within re_density l0 that approach each other,
    v_ij . r_ij < 0 (v_ij = u_i - u_j, r_ij = x_i - x_j; the same product as
    (u_j - u_i) . (x_j - x_i)),
        mu_ij = l0 v_ij . r_ij / (|r_ij|^2 + eta^2),   eta^2 = 0.01 l0^2,
        Pi_ij = -alpha c mu_ij  (>= 0; 0 for receding pairs),
    a pair pressure (per unit density) that enters as the MPS gradient does,
        du_i/dt = (d/n0) sum_j Pi_ij (x_i - x_j) / |r_ij|^2 w_ij,
    central and antisymmetric in i, j: linear and angular momentum are conserved between
    fluid particles. alpha = Params.av_alpha; c = sqrt(|g| l0), the velocity scale of the
    lattice's own sliding mode (growth ~ sqrt(g/l0), docs/decisions.md), which needs neither
    the scene's depth nor a sound speed. On a smooth field, summed over both signs, the term is
    (alpha c l0/8) (lap u + 2 grad div u): Monaghan's 2-D nu = alpha c h/8 with h -> l0, so
    nu_art ~ alpha sqrt(g) l0^1.5 -> 0 with resolution. Wall and dummy neighbours count at
    their own velocity (the wall's) when Config.av_walls, else only fluid neighbours.
    Config.av_pairs = "all" applies Pi_ij to receding pairs too (negative there), the form
    of the delta-SPH viscous term (Antuono, Colagrossi, Marrone & Molteni 2010, Comput.
    Phys. Commun. 181:532): a linear viscosity with no rectified part.
    """
    nf = config.n_fluid
    l0 = config.l0
    dist = p.dist[:nf]
    w = p.w_density[:nf]
    neighbours = w > 0
    if not config.method.av_walls:
        neighbours = neighbours & (p.index[:nf] < nf)
    if config.method.av_reconstruction:
        approach = _reconstructed_approach(config, p, velocity, neighbours)
    else:
        approach = operators.along(p, velocity, nf)  # (u_j - u_i) . (x_j - x_i)
    use = neighbours
    if config.method.av_pairs == "approaching":
        use = use & (approach < 0)
    g = jnp.sqrt(operators.dot(params.gravity, params.gravity))
    c = jnp.sqrt(g * l0)
    alpha = 0.0 if params.av_alpha is None else params.av_alpha
    d2 = jnp.where(use, dist * dist, 1.0)
    pi = -alpha * c * l0 * approach / (d2 + 0.01 * l0 * l0)  # Pi_ij >= 0 where used
    coef = jnp.where(use, pi * w / d2, 0.0)
    return -config.dim / config.n0 * operators.sum_along(p, coef)


def _reconstructed_approach(
    config: Config, p: operators.Pairs, velocity: jnp.ndarray, use: jnp.ndarray
) -> jnp.ndarray:
    """v_ij . r_ij (n_fluid, K) with the linearly reconstructed velocity difference
    v_ij = u_j - u_i - (G_i + G_j) r_ij / 2, G the velocity gradient of the corrected
    operator over the pairs `use` (operators.corrected_gradient, exact for a linear field):
    the part of the difference that the linear part of the flow does not explain, as in the
    corrected differences of the delta-SPH diffusive term (Antuono et al. 2010). A locally
    linear flow then feels no artificial viscosity; particle-scale noise does."""
    nf, d = config.n_fluid, config.dim
    index = jnp.where(use, p.index[:nf], 0)
    r = [rk[:nf] for rk in p.r]
    c = operators.corrective_matrix(config, p, use)  # one C_i for every component
    approach = 0.0
    for k in range(d):
        grad = operators.corrected_gradient(config, p, velocity[:, k], use, c)  # (nf, d)
        linear = operators.total(
            (grad[:, b, None] + fusion.take(grad[:, b], index)) * r[b] for b in range(d)
        )  # (G_i + G_j) r_ij, component k
        du = operators.difference(velocity[:, k], p.index[:nf])
        approach = approach + (du - 0.5 * linear) * r[k]
    return jnp.where(use, approach, 0.0)


def _measure_probes(config: Config, state: State) -> jnp.ndarray:
    if not config.probes:
        return jnp.zeros((0,), state.position.dtype)
    with jax.named_scope("probes"):
        return probes.measure(config, state.position, state.pressure)


def _divergence_velocity(config: Config, params: Params, state: State, u_star: jnp.ndarray):
    """The velocities whose divergence drives the mixed source: u* on the fluid and, under the
    Neumann wall condition, the tank particles' own prediction U* = dt f (they rest in the
    tank frame, f = `boundary.wall_body_force`).

    The Neumann condition n . grad p = rho n . f already supplies the pressure that holds the
    fluid against f at the wall. Against walls at rest the divergence would count the same
    dt f a second time, as the fluid's approach to the wall: at rest, the velocity term then
    carried several times the hydrostatic field, against a density term of the opposite sign
    (docs/decisions.md)."""
    if config.method.wall_condition != "neumann" or config.n_dummy == 0:
        return u_star
    nf = config.n_fluid
    tank = boundary.wall_body_force(params, state.position[nf:], state.time)
    return u_star.at[nf:].set(params.dt * tank)


def _source(
    config: Config,
    params: Params,
    state: State,
    table: NeighborTable,
    u0: jnp.ndarray,
    u_star: jnp.ndarray,
    n_star: jnp.ndarray,
    ghost_row: jnp.ndarray | None,
) -> jnp.ndarray:
    """The PPE's right-hand side b (n_active,) of Config.source (pressure.py), from the
    neighbour table exact at x^n; on a ghost-surface row (`ghost_row`) without its density
    term, since the deficit of n there is the truncated support's."""
    method = config.method.source
    if method == "density":
        source = pressure.density_source(config, params, n_star)
        return source if ghost_row is None else jnp.where(ghost_row, 0.0, source)
    near_n = operators.pairs(config, state.position, table, near=True)
    u_div = _divergence_velocity(config, params, state, u_star)
    if method == "mixed":
        n_ref = (
            operators.number_density(near_n)
            if config.method.density_reference == "start"
            else n_star
        )
        div_u = operators.divergence(config, near_n, u_div)
        source = pressure.mixed_source(config, params, div_u, n_ref)
        if ghost_row is None:
            return source
        return jnp.where(ghost_row, -params.rho / params.dt * div_u, source)
    rate_star = operators.density_rate(config, near_n, u_div)
    hs = pressure.hs_source(config, params, rate_star)
    if method == "hs":
        return hs
    rate = operators.density_rate(config, near_n, u0)
    n_k = operators.number_density(near_n)
    source = pressure.ecs_source(config, params, rate_star, rate, n_k)
    return source if ghost_row is None else jnp.where(ghost_row, hs, source)


def step(config: Config, params: Params, state: State) -> tuple[State, Diagnostics]:
    """Advance `state` by params.dt: (static config, params, state) -> (state, diagnostics)."""
    search = _search(config, state.position, state.velocity)
    new_state, _, _, diag = advance(config, params, state, search, first_solver(config, state))
    return new_state, diag


def advance(
    config: Config, params: Params, state: State, search: _Search, solver: _Solver
) -> tuple[State, _Search, _Solver, Diagnostics]:
    """`step` with the neighbour table of an earlier step (searched again if no longer exact
    at x^n) and what the earlier steps' solves left (`_Solver`): (config, params, state,
    table, solver) -> (state, table, solver, diagnostics)."""
    nf = config.n_fluid
    dt = params.dt
    x0, u0 = state.position, state.velocity
    # a fluid particle that left the grid stays where it left, at rest, without neighbours
    parked = neighbors.parked(config, x0)
    u0 = u0.at[:nf].set(jnp.where(parked[:, None], 0.0, u0[:nf]))

    # 1. neighbours
    search = _refresh(config, search, x0, u0)

    # 2. explicit viscosity + body force (the passes at re_density take the near table)
    with jax.named_scope("explicit"):
        table_n = search.table  # exact at x^n (the refreshes below may search again at x*)
        pairs_n = operators.pairs(config, x0, table_n)
        lap_u = operators.laplacian(config, pairs_n, u0)[:nf]
        if params.motion is None:
            body = params.gravity
        else:  # tank-frame fictitious forces (motion.py)
            with jax.named_scope("motion"):
                body = params.motion.body_force(params.gravity, state.time, x0[:nf], u0[:nf])
        if config.method.artificial_viscosity:
            with jax.named_scope("artificial_viscosity"):
                body = body + artificial_viscosity(config, params, pairs_n, u0)
        u_star = u0.at[:nf].add(dt * (params.nu * lap_u + body))
        x_star = x0.at[:nf].add(dt * u_star[:nf])
    search = _refresh(config, search, x_star, u_star)

    # 3. collision safeguard
    if config.method.collision:
        with jax.named_scope("collision"):
            near_star = operators.pairs(config, x_star, search.table, near=True)
            x_star, u_star = collide(config, near_star, x_star, u_star, dt)
            # a violent collision may outrun the skin
            search = _refresh(config, search, x_star, u_star)
    with jax.named_scope("star_pairs"):
        pairs_star = operators.pairs(config, x_star, search.table)
        near_star = operators.pairs(config, x_star, search.table, near=True)
        displacement = _max_shift(config, x_star, search.origin)

        # 4. number density and free surface
        n_star = operators.number_density(near_star)
        surface = pressure.free_surface(config, near_star, n_star)
        if config.method.free_surface == "ghost":  # surface rows keep their unknown (config.py)
            ghost = pressure.ghost_weight(config, pairs_star, surface)
            dirichlet = surface & (ghost <= 1e-3 * config.n0_laplacian)
            ghost = jnp.where(dirichlet, 0.0, ghost)
            ghost_row = surface[: config.n_active] & ~dirichlet
        else:
            ghost, dirichlet, ghost_row = None, surface, None
        blend = None
        if config.method.surface_blend > 0:
            blend = pressure.surface_weight(config, near_star, n_star, surface)
            dirichlet = blend >= 1.0

    # 5. pressure
    with jax.named_scope("source"):
        source = _source(config, params, state, table_n, u0, u_star, n_star, ghost_row)
    neumann = config.method.wall_condition == "neumann" and config.n_dummy > 0
    if neumann:
        with jax.named_scope("neumann"):
            offsets = boundary.dummy_offsets(config, params, x_star, state.time + dt)
            na = config.n_active
            wall_force = params.rho * boundary.wall_body_force(
                params, x_star[nf:na], state.time + dt
            )
            couplings = boundary.neumann_couplings(config, pairs_star, x_star, offsets, wall_force)
    else:
        couplings = None
    surface_value = None
    if config.method.free_surface == "extrapolated":
        with jax.named_scope("surface_pressure"):
            previous = state.pressure if neumann else state.pressure[: config.n_active]
            surface_value = pressure.surface_pressure(config, near_star, surface, previous)
    with jax.named_scope("assemble"):
        system = pressure.assemble(
            config,
            params,
            pairs_star,
            dirichlet,
            source,
            couplings,
            x_star,
            ghost,
            surface_value,
            blend,
        )
    with jax.named_scope("solve"):
        built, solver = _preconditioner(config, system, solver)
        p_new, info = pressure.solve(config, system, _start(solver), built)
        solver = _remember(solver, p_new)
        if config.method.clip_negative_pressure:
            p_new = jnp.maximum(p_new, 0.0)
        p_all = boundary.full_pressure(config, p_new, offsets) if neumann else p_new
        if config.method.clip_negative_pressure:
            p_all = jnp.maximum(p_all, 0.0)

    # 6. pressure correction
    with jax.named_scope("correction"):
        air = None if ghost is None else surface[: config.n_active]
        grad_p = operators.pressure_gradient(config, near_star, p_all, air)[:nf]
        du = -dt / params.rho * grad_p
        velocity = u_star.at[:nf].add(du)
        position = x_star.at[:nf].add(dt * du)
        speed = jnp.sqrt(operators.dot(velocity[:nf], velocity[:nf]))
        u_max = jnp.max(speed)
        a_max = jnp.maximum(
            jnp.max(operators.dot(u_star[:nf] - u0[:nf], u_star[:nf] - u0[:nf])),
            jnp.max(operators.dot(du, du)),
        )
        a_max = jnp.sqrt(a_max) / dt

    if config.method.dynamic_stabilisation:
        with jax.named_scope("stabilise"):
            search = _refresh(config, search, position, velocity)
            near_ds = operators.pairs(config, position, search.table, near=True)
            position, velocity = stabilise(config, near_ds, position, velocity, dt)
            speed = jnp.sqrt(operators.dot(velocity[:nf], velocity[:nf]))
            u_max = jnp.max(speed)

    # 7. particle shifting
    if config.method.shifting:
        with jax.named_scope("shifting"):
            search = _refresh(config, search, position, velocity)
            near_new = operators.pairs(config, position, search.table, near=True)
            dr = shifting.shift(config, near_new, surface, u_max, params.shift_coefficient, dt)
            position = position.at[:nf].add(dr)

    position = position.at[:nf].set(jnp.where(parked[:, None], x0[:nf], position[:nf]))
    velocity = velocity.at[:nf].set(jnp.where(parked[:, None], 0.0, velocity[:nf]))

    # diagnostics and error flags
    finite = (
        jnp.all(jnp.isfinite(position))
        & jnp.all(jnp.isfinite(velocity))
        & jnp.all(jnp.isfinite(p_all))
    )
    flags = (
        search.flags
        | jnp.where(finite, 0, Flag.NONFINITE)
        | jnp.where(displacement > 0.5 * config.search.skin, Flag.SKIN_EXCEEDED, 0)
        | jnp.where(info.residual > 10 * config.tolerance, Flag.CG_NOT_CONVERGED, 0)
        | jnp.where(system.needed > config.ppe_columns, Flag.PPE_OVERFLOW, 0)
    ).astype(jnp.int32)
    new_state = State(
        position=position,
        velocity=velocity,
        pressure=state.pressure.at[: p_all.shape[0]].set(p_all),
        time=state.time + dt,
        step=state.step + 1,
    )
    diag = Diagnostics(
        time=new_state.time,
        dt=dt,
        u_max=u_max,
        acceleration=a_max,
        courant=u_max * dt / config.l0,
        cg_iterations=info.iterations,
        cg_residual=info.residual,
        n_surface=jnp.sum(surface, dtype=jnp.int32),
        density_max=jnp.max(n_star[:nf]) / config.n0,
        max_neighbors=search.max_count,
        max_row=search.max_row,
        ppe_neighbors=system.needed,
        near_neighbors=search.max_near,
        rebuilt=search.rebuilt.astype(jnp.int32),
        # a build sets the age to 1 (with mg_reuse = 1 it stays at its start, 1)
        preconditioner_built=jnp.asarray(config.multigrid & (solver.age == 1), jnp.int32),
        max_displacement=displacement,
        flags=flags,
        escaped=jnp.sum(neighbors.parked(config, position), dtype=jnp.int32),
        probes=_measure_probes(config, new_state),
    )
    return new_state, search, solver, diag


class Carry(NamedTuple):
    """What a rollout hands from step to step besides the state: the neighbour table with
    the positions it was built at (`_Search`) and what the PPE solves left (`_Solver`). A
    run cut into chunks that hand it on takes exactly the steps of one scan over all of them,
    bit for bit (`simulate` carries it across its output intervals and stores it for a
    restart)."""

    search: _Search
    solver: _Solver
    dt: jnp.ndarray  # the size of the next step (Config.adaptive_dt; params.dt otherwise)


def first_carry(config: Config, params: Params, state: State) -> Carry:
    """The carry at the start of a run: a search at (ahead of) the state's positions,
    `first_solver`, and params.dt as the first step."""
    search = _search(config, state.position, state.velocity)
    return Carry(search, first_solver(config, state), jnp.asarray(params.dt, state.time.dtype))


def advance_carried(
    config: Config, params: Params, state: State, carry: Carry, dt: jnp.ndarray | None = None
) -> tuple[State, Carry, Diagnostics]:
    """One step from `carry`: of params.dt, or with Config.adaptive_dt of `dt` (default: the
    carried proposal carry.dt), after which the carry proposes the next (`timestep.next_dt`).
    Hands on the neighbour table (its `rebuilt` count reset) and the solver."""
    adaptive = config.limits.adaptive_dt
    if adaptive:
        params = params.replace(dt=carry.dt if dt is None else dt)
    new_state, search, solver, diag = advance(config, params, state, carry.search, carry.solver)
    search = search._replace(rebuilt=jnp.zeros_like(search.rebuilt))
    proposal = (
        timestep.next_dt(config, params, carry.dt, diag.u_max, diag.acceleration)
        if adaptive
        else carry.dt
    )
    return new_state, Carry(search, solver, proposal), diag


def scan_steps(
    config: Config, params: Params, state: State, carry: Carry, n_steps: int
) -> tuple[State, Carry, Diagnostics]:
    """lax.scan of the step over n_steps from `carry` (`first_carry` at the start of a run):
    (final state, carry after it, stacked Diagnostics).

    The neighbour table is carried through the scan, searched again only in the steps where
    some particle has moved more than skin/2 from where it was built; so are the last two
    PPE solutions, from which each solve starts (`_start`), and the multigrid preconditioner
    (`_preconditioner`).
    """

    def body(both, _):
        new_state, new_carry, diag = advance_carried(config, params, *both)
        return (new_state, new_carry), diag

    (final, carry), diags = jax.lax.scan(body, (state, carry), None, length=n_steps)
    return final, carry, diags


def rollout_steps(config: Config, params: Params, state: State, n_steps: int):
    """lax.scan of the step over n_steps from `state`: (final state, stacked Diagnostics)."""
    final, _, diags = scan_steps(config, params, state, first_carry(config, params, state), n_steps)
    return final, diags
