"""The pressure Poisson equation (PPE): source, SPD operator, preconditioned CG.

Classic MPS (Koshizuka & Oka 1996) solves, for every active (fluid or wall) particle i that is
not on the free surface,

    <lap p>_i - kappa rho/dt^2 p_i = -gamma rho/dt^2 (n*_i - n0)/n0,

with p = 0 on the free surface (Dirichlet). We solve A p = b with

    (A p)_i = c sum_j w_ij (p_i - p~_j) + kappa rho/dt^2 p_i,   c = 2d/(lambda0 n0),
    b_i     = gamma rho/dt^2 (n*_i - n0)/n0,

where j runs over active neighbours (dummy walls carry no unknown) and p~_j = 0 when j is a
surface particle. Surface rows are the identity with b_i = 0. Because w_ij = w_ji and the
Dirichlet columns are moved to the right-hand side (where they contribute zero), A is symmetric;
it is a weighted graph Laplacian plus a non-negative diagonal, positive definite when every
connected cluster touches the surface or kappa > 0. That is what CG and its implicit adjoint
(`lax.custom_linear_solve(..., symmetric=True)`) need.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps.core import fusion, kernels, multigrid, neighbors, operators
from jaxmps.core.config import Config
from jaxmps.core.operators import Pairs
from jaxmps.core.state import Params


class PPE(NamedTuple):
    """The assembled (matrix-free) system: index and weight (K, n_active), column-major (one
    row per neighbour slot, so the matvec gathers one contiguous index vector per slot;
    unused slots point at the row itself with weight 0), the surface mask, the diagonal and
    the right-hand side; `cell` (n_active, 2): the multigrid cell of each unknown
    (`multigrid.particle_cells`; None for Jacobi); `needed`: the most couplings of one row,
    which must not exceed the K = Config.ppe_columns kept (else PPE_OVERFLOW)."""

    index: jnp.ndarray
    weight: jnp.ndarray
    dirichlet: jnp.ndarray
    diagonal: jnp.ndarray
    rhs: jnp.ndarray
    cell: jnp.ndarray | None = None
    needed: jnp.ndarray | None = None


class SolveInfo(NamedTuple):
    iterations: jnp.ndarray
    residual: jnp.ndarray  # ||b - A p|| / ||b|| (0 when b = 0)


def density_source(config: Config, params: Params, n_star: jnp.ndarray) -> jnp.ndarray:
    """b_i = gamma rho/dt^2 (n*_i - n0)/n0  (Koshizuka & Oka 1996, relaxed by gamma)."""
    return params.gamma * params.rho / params.dt**2 * (n_star - config.n0) / config.n0


def mixed_source(
    config: Config, params: Params, divergence: jnp.ndarray, n_ref: jnp.ndarray
) -> jnp.ndarray:
    """b_i = -rho/dt <div u*>_i + gamma rho/dt_ref^2 (n_ref_i - n0)/n0.

    From the discrete continuity equation (n^{k+1} - n^k)/dt = -n0 div u^{k+1} with the
    target n^{k+1} = n0 and u^{k+1} = u* - dt/rho grad p:
        <lap p> = rho/dt div u* - rho/dt^2 (n^k - n0)/n0,
    i.e. gamma = 1, n_ref = n^k (the density at the start of the step) and dt_ref = dt: the
    velocity divergence drives the solve and the density deviation corrects the drift of n.
    Measured (docs/validation.md, ablation): gamma = 1 is as noisy as the classic source, and with
    dt_ref = dt any fixed gamma makes the noise grow as dt shrinks, because the density term
    then stiffens as 1/dt^2. The preset therefore keeps the density term's time scale at the
    scene's Courant step, dt_ref = Params.dt_ref (set when the scene is built, unchanged when
    a run refines dt), with gamma = 0.1: the divergence term, whose noise does not grow with
    1/dt, carries the solve. (Sign: b is the right-hand side of A = -lap.)
    """
    return (
        -params.rho / params.dt * divergence
        + params.gamma * params.rho / params.dt_ref**2 * (n_ref - config.n0) / config.n0
    )


def hs_source(config: Config, params: Params, rate: jnp.ndarray) -> jnp.ndarray:
    """b_i = rho/(n0 dt) (Dn*/Dt)_i: the higher-order source of Khayyer & Gotoh (2009,
    Coastal Eng. 56:419), <lap p> = -rho/(n0 dt) Dn*/Dt, from the time derivative of the
    number density under u* (operators.density_rate) instead of its deviation."""
    return params.rho / (config.n0 * params.dt) * rate


def ecs_source(
    config: Config, params: Params, rate_star: jnp.ndarray, rate: jnp.ndarray, n: jnp.ndarray
) -> jnp.ndarray:
    """The higher-order source with the error-compensating source of Khayyer & Gotoh (2011,
    J. Comput. Phys. 230:3093):

        b_i = rho/(n0 dt) [(Dn*/Dt)_i + alpha_i (Dn/Dt)^k_i] + beta_i rho/(n0 dt^2) (n^k_i - n0),
        alpha_i = |n^k_i - n0| / n0,   beta_i = |dt (Dn/Dt)^k_i| / n0,

    with n^k and (Dn/Dt)^k at the start of the step (`n`, `rate`: the kinematic rate at u^k,
    the limit of the paper's (n^k - n^{k-1})/dt). The coefficients vanish where the density
    neither deviates nor changes, so the terms act only where the error is, without a tuned
    constant; both raise the pressure where the water is compressed."""
    alpha = jnp.abs(n - config.n0) / config.n0
    beta = jnp.abs(params.dt * rate) / config.n0
    scale = params.rho / (config.n0 * params.dt)
    return scale * (rate_star + alpha * rate) + beta * scale / params.dt * (n - config.n0)


def support_asymmetry(config: Config, p: Pairs) -> jnp.ndarray:
    """|m_i| [m] (n_fluid,), m_i = sum_j w_ij r_ij over the density support: zero on a full
    support, m_s l0 on a flat lattice surface (Config.surface_moment)."""
    m = operators.sum_along(p, p.w_density[: config.n_fluid])
    return jnp.sqrt(operators.dot(m, m))


def free_surface(config: Config, p: Pairs, n: jnp.ndarray) -> jnp.ndarray:
    """The free-surface rows (n_active,) of number densities n (p: the pairs at re_density).

    n_i < beta n0 (Koshizuka & Oka 1996); with Method.surface_asymmetry = a > 0 also every
    fluid particle whose support is one-sided, |m_i| > a m_s l0 with the first moment
    m_i = sum_j w_ij r_ij (zero on a full support, m_s l0 on a flat lattice surface,
    kernels.surface_moment): the neighbour-distribution test of Khayyer, Gotoh & Shao (2009,
    Appl. Ocean Res. 31:111) added to the density test, not in its place. It flags the
    surface particle that a lateral cluster lifts to n_i >= beta n0, which the density test
    leaves as an interior row without neighbours above, whose pressure falls to 0 and throws
    it out of the water. A compressed particle (n_i >= n0) keeps its row: its density term is
    what pushes a cluster apart, and a cluster held at a Dirichlet value grows until the row
    returns with a pressure spike (docs/decisions.md). Wall rows keep the density test
    (their dummies are one-sided). With Method.surface_count = c > 0 a fluid row with
    n_i < beta n0 is a surface row only if it also has fewer than c N0 neighbours within re
    (the neighbour-count test of Lee, Park, Kim & Hwang 2011, CMAME 200:1113): a dip of n_i
    under a full count of neighbours is an interior particle."""
    surface = n < config.method.surface_beta * config.n0
    nf = config.n_fluid
    if config.method.surface_count > 0:
        count = jnp.sum(p.w_density[:nf] > 0, axis=1)
        few = count < config.method.surface_count * config.neighbor_count0
        surface = surface.at[:nf].set(surface[:nf] & few)
    if config.method.surface_asymmetry == 0:
        return surface
    size = support_asymmetry(config, p)
    one_sided = (size > config.method.surface_asymmetry * config.surface_moment) & (
        n[:nf] < config.n0
    )
    return surface.at[:nf].set(surface[:nf] | one_sided)


def surface_weight(config: Config, p: Pairs, n: jnp.ndarray, surface: jnp.ndarray) -> jnp.ndarray:
    """s_i in [0, 1] (n_active,) of Method.surface_blend = w: how far a flagged row of
    `free_surface` (`surface`) is from its PPE row, s_i = min(1, margin_i / w), with the
    margin by which it passes its test: beta - n_i/n0 (density test), |m_i|/m_s - a
    (neighbour-distribution test; the larger of the two where both flag it). s = 0 off the
    surface set and s = 1 is a Dirichlet row; `assemble` holds a row with 0 < s < 1
    towards its Dirichlet value by the penalty kappa_i = D_i s_i / (1 - s_i) (D_i its
    diagonal; a Dirichlet condition held by a penalty, Babuska 1973), a continuous path
    between the two rows, so that the pressure of a particle that crosses a threshold
    changes over the steps it takes to cross the band, not in one."""
    width = config.method.surface_blend
    margin = config.method.surface_beta - n / config.n0
    if config.method.surface_asymmetry > 0:
        nf = config.n_fluid
        size = support_asymmetry(config, p)
        excess = size / config.surface_moment - config.method.surface_asymmetry
        margin = margin.at[:nf].max(jnp.where(n[:nf] < config.n0, excess, -1.0))
    return jnp.where(surface, jnp.clip(margin / width, 0.0, 1.0), 0.0)


def ghost_weight(config: Config, p: Pairs, surface: jnp.ndarray) -> jnp.ndarray:
    """a_i (n_active,) of Config.free_surface = "ghost": the weight by which a free-surface
    fluid row couples to p = 0 on the surface l0/2 beyond it; zero on every other row.

    Symmetric ghost-fluid Dirichlet condition (Gibou, Fedkiw, Cheng & Kang 2002): a
    neighbour across the interface, whose pressure the row would need, is replaced by the
    linear extrapolation of p_i to the interface value p_I = 0 at the fraction theta of
    the way; the coupling (p_i - p_ghost)/h then becomes p_i/(theta h), a diagonal term.
    Here the missing neighbours j of a surface particle i (those a full lattice would put
    in its Laplacian support) carry p_j = p_i (1 - (r_ij . n_i)/(l0/2)), p = 0 on the plane
    l0/2 beyond i along the outward normal n_i, so that
        sum_missing w_ij (p_i - p_j) = p_i (2/l0) m_i . n_i = a_i p_i,
    with m_i = sum_missing w_ij r_ij = -sum_j w_ij r_ij over the neighbours present (a full
    lattice's weighted sum of r_ij vanishes) and n_i = m_i/|m_i|: a_i = (2/l0) |m_i|. On a
    lattice under a flat surface the row then holds for p = rho g (y_top + l0/2 - y).
    Wall particles keep the Dirichlet row (walls above the water)."""
    nf = config.n_fluid
    w = p.w_laplacian[:nf]
    m = [-jnp.sum(w * r[:nf], axis=1) for r in p.r]
    a = 2.0 / config.l0 * jnp.sqrt(operators.total(mk * mk for mk in m))
    a = jnp.where(surface[:nf], a, 0.0)
    return jnp.zeros(config.n_active, a.dtype).at[:nf].set(a)


def surface_depth(config: Config, size: jnp.ndarray) -> jnp.ndarray | float:
    """delta_s [m] of `surface_pressure` for first moments |m_s| = `size` [m]: l0/2
    (Method.surface_depth = "half"), or ("moment") the depth below a flat free surface
    at which a continuous support lacks the moment |m_s|, M(delta) = |m_s| M(1/2) / m_flat
    (M: kernels.half_space_moment; m_flat: Config.surface_moment, a lattice surface
    particle's), so a flat surface row keeps l0/2, a particle whose support is less
    one-sided sits deeper (up to re under a full support) and one more one-sided, a
    corner or a thin film, higher (down to 0)."""
    if config.method.surface_depth == "half":
        return 0.5 * config.l0
    depths, moments = map(np.asarray, kernels.half_space_moment(config.method.re_density))
    scale = float(np.interp(0.5, depths, moments)) / config.surface_moment
    # M decreases with depth: interpolate over the reversed (increasing) moments
    return config.l0 * jnp.interp(size * scale, moments[::-1], depths[::-1])


def surface_pressure(
    config: Config, p: Pairs, surface: jnp.ndarray, previous: jnp.ndarray
) -> jnp.ndarray:
    """The Dirichlet values (n_active,) of Config.free_surface = "extrapolated": on a
    free-surface fluid particle s, p_s = max(0, -delta_s n_s . <grad p^n>_s), the pressure
    delta_s inside the surface of a field whose gradient is the previous step's
    (`previous`: State.pressure, the dummies' included under Neumann walls), with the
    outward normal n_s = m_s/|m_s|, m_s = -sum_j w_sj r_sj over the density support; zero
    elsewhere and where the support has no direction (|m_s| < 0.1 l0, an isolated drop).
    delta_s = l0/2 (Method.surface_depth = "half"): under a flat surface at rest the rows
    then hold for p = rho g (y_top + l0/2 - y), which the particle surface misses by
    rho g l0/2. "moment": delta_s from |m_s| (`surface_depth`)."""
    nf = config.n_fluid
    grad = operators.pressure_gradient(config, p, previous)[:nf]
    m = -operators.sum_along(p, p.w_density[:nf])
    size = jnp.sqrt(operators.dot(m, m))
    has_normal = size > 0.1 * config.l0
    inward = operators.dot(grad, m)
    value = -surface_depth(config, size) * inward / jnp.where(has_normal, size, 1.0)
    value = jnp.where(surface[:nf] & has_normal, jnp.maximum(value, 0.0), 0.0)
    return jnp.zeros(config.n_active, value.dtype).at[:nf].set(value)


def assemble(
    config: Config,
    params: Params,
    p: Pairs,
    dirichlet: jnp.ndarray,
    source: jnp.ndarray,
    neumann: tuple | None = None,
    position: jnp.ndarray | None = None,
    ghost: jnp.ndarray | None = None,
    dirichlet_value: jnp.ndarray | None = None,
    blend: jnp.ndarray | None = None,
) -> PPE:
    """Build the symmetric system for the active particles; `dirichlet` marks the rows
    whose pressure is given: 0, or `dirichlet_value` (n_active,) where it is given
    (Config.free_surface = "extrapolated"; its couplings move to the neighbours' right-hand
    sides, so A stays symmetric).

    Classic walls: couplings w_ij to active neighbours only. With `neumann` =
    (target, weight, constant) from `boundary.neumann_couplings`, dummy columns couple to
    their wall particle and the constants of the wall extrapolation join the right-hand side.
    `position` (the positions the pairs were computed at) places the unknowns in the
    multigrid cells; it is needed only when Config.multigrid is on. `ghost`: the weights
    a_i of `ghost_weight`, added as c a_i to the diagonal (Config.free_surface = "ghost").
    `blend`: the weights s_i of `surface_weight` (Method.surface_blend); a row with
    0 < s_i < 1 keeps its unknown and gains kappa_i (p_i - t_i), kappa_i = D_i s_i/(1 - s_i),
    t_i its `dirichlet_value` (0 where none is given): a diagonal term, so A stays SPD.
    """
    coef = operators.laplacian_coefficient(config)
    if neumann is None:
        target = p.index
        w = jnp.where(p.active, coef * p.w_laplacian, 0.0)
        extra = 0.0
    else:
        target, weight, constant = neumann
        w = coef * weight
        extra = coef * constant
    shift = config.method.compressibility * params.rho / params.dt**2
    if ghost is not None:
        shift = shift + coef * ghost
    diagonal = jnp.where(dirichlet, 1.0, jnp.sum(w, axis=1) + shift)
    if dirichlet_value is None:
        rhs = jnp.where(dirichlet, 0.0, source + extra)
    else:
        given = jnp.where(dirichlet, dirichlet_value, 0.0)
        known = jnp.sum(w * fusion.take(given, target), axis=1)
        rhs = jnp.where(dirichlet, given, source + extra + known)
    if blend is not None:
        held = (blend > 0) & ~dirichlet
        kappa = jnp.where(held, diagonal * blend / jnp.where(held, 1.0 - blend, 1.0), 0.0)
        diagonal = diagonal + kappa
        if dirichlet_value is not None:
            rhs = rhs + kappa * dirichlet_value
    # no coupling in a Dirichlet row (the identity: diagonal 1) or to a Dirichlet column
    # (p~_j = 0): the matvec then needs no mask, and the packing keeps fewer columns
    w = jnp.where(dirichlet[:, None] | fusion.take(dirichlet, target), 0.0, w)
    # written once: the row sums, the coupling mask and the packing's gather would otherwise
    # each recompute the (Neumann) weights and the column map (fusion.py); bit-identical
    w, target = fusion.materialised(w, target)
    rows = jnp.arange(config.n_active, dtype=target.dtype)
    couples = w != 0
    needed = jnp.max(jnp.sum(couples, axis=1, dtype=jnp.int32))
    n_table = w.shape[1]
    if config.ppe_columns < n_table:  # pack the couplings into the first ppe_columns columns
        column = neighbors.compact_columns(couples, config.ppe_columns)
        kept = column < n_table
        flat = rows[None, :] * n_table + jnp.where(kept, column, 0)
        w_t = jnp.where(kept, fusion.take(w.ravel(), flat), 0.0)
        target_t = jnp.where(kept, fusion.take(target.ravel(), flat), rows[None, :])
    else:
        w_t = w.T
        target_t = jnp.where(couples, target, rows[:, None]).T  # dummies carry no unknown
    cell = None
    if config.multigrid:
        if position is None:
            raise ValueError("the multigrid preconditioner needs the positions of the unknowns")
        cell = multigrid.particle_cells(config, position[: config.n_active])
    # K-major for the matvec, written once: every consumer would otherwise recompute the
    # weights through the transpose (fusion.py)
    w_t, target_t = fusion.materialised(w_t, target_t)
    return PPE(target_t, w_t, dirichlet, diagonal, rhs, cell, needed)


def apply(system: PPE, x: jnp.ndarray) -> jnp.ndarray:
    """A x: diagonal x_i - sum_j w_ij x~_j on unknown rows, x_i on Dirichlet rows.

    The assembly has zeroed every coupling of a Dirichlet row (diagonal 1) and to a Dirichlet
    column (x~_j = 0), so this is diagonal x_i - sum_j w_ij x_j on every row, with no mask.
    Written as one gather per neighbour slot, summed in a Python loop: XLA then fuses the K
    gathers and the sum into a single pass over the rows (faster on CPU than gathering the
    (n, K) block at once, which is materialised before the reduction: docs/decisions.md).
    """
    return matvec(system)(x)


def matvec(system: PPE) -> Callable[[jnp.ndarray], jnp.ndarray]:
    """x -> A x (`apply`), with the system's index made ready once for the gathers of every
    call (`fusion.prepared`: an ensemble's member offsets, added outside the CG loop)."""
    ids = fusion.prepared(system.index, system.diagonal.shape[-1])

    def product(x: jnp.ndarray) -> jnp.ndarray:
        out = system.diagonal * x
        for k in range(ids.shape[0]):
            out = out - system.weight[k] * fusion.take_prepared(x, ids[k])
        return out

    return product


def pcg(
    matvec: Callable, b: jnp.ndarray, x0: jnp.ndarray, precondition: Callable, tol, maxiter: int
) -> tuple[jnp.ndarray, SolveInfo]:
    """Preconditioned conjugate gradients (z = M r by `precondition`, M symmetric positive
    definite) until ||r|| <= tol ||b|| or maxiter.

    Returns the solution and (iterations, ||r|| / ||b||) so convergence is visible. b = 0
    (e.g. the adjoint solve of an output that does not enter a loss) returns x = 0 at once;
    the divisions are guarded so that an exactly converged residual cannot produce 0/0.
    """
    b_norm = jnp.linalg.norm(b)
    threshold = tol * b_norm
    x0 = jnp.where(b_norm > 0, x0, 0.0)
    r = b - matvec(x0)
    z = precondition(r)
    state0 = (x0, r, z, jnp.vdot(r, z), jnp.asarray(0, jnp.int32))

    def cond(s):
        _, r, _, _, k = s
        return (jnp.linalg.norm(r) > threshold) & (k < maxiter) & (b_norm > 0)

    def body(s):
        x, r, d, rz, k = s
        ad = matvec(d)
        dad = jnp.vdot(d, ad)
        alpha = jnp.where(dad > 0, rz / jnp.where(dad > 0, dad, 1.0), 0.0)
        x = x + alpha * d
        r = r - alpha * ad
        z = precondition(r)
        rz_new = jnp.vdot(r, z)
        d = z + jnp.where(rz != 0, rz_new / jnp.where(rz != 0, rz, 1.0), 0.0) * d
        return x, r, d, rz_new, k + 1

    x, r, _, _, k = jax.lax.while_loop(cond, body, state0)
    residual = jnp.where(b_norm > 0, jnp.linalg.norm(r) / jnp.where(b_norm > 0, b_norm, 1.0), 0.0)
    return x, SolveInfo(k, residual)


def jax_cg(
    matvec: Callable, b: jnp.ndarray, x0: jnp.ndarray, precondition: Callable, tol, maxiter: int
) -> tuple[jnp.ndarray, SolveInfo]:
    """`jax.scipy.sparse.linalg.cg` until ||r|| <= tol ||b|| or maxiter, as a drop-in for
    `pcg`: the residual measured once after it by one more matvec, the iteration count not
    known (-1)."""
    x, _ = jax.scipy.sparse.linalg.cg(
        matvec, b, x0=x0, tol=tol, atol=0.0, maxiter=maxiter, M=precondition
    )
    b_norm = jnp.linalg.norm(b)
    r_norm = jnp.linalg.norm(b - matvec(x))
    residual = jnp.where(b_norm > 0, r_norm / jnp.where(b_norm > 0, b_norm, 1.0), 0.0)
    return x, SolveInfo(jnp.asarray(-1, jnp.int32), residual)


class Preconditioner(NamedTuple):
    """The multigrid preconditioner: the system it was built from (its couplings and diagonal
    smooth on the particle level) and its hierarchy (jaxmps.core.multigrid). It is a fixed
    symmetric positive definite operator whichever step's system built it, so a rollout may
    reuse it while the unknowns stay the same (Config.mg_reuse, step.py); CG converges to
    the current system's solution either way, only the iteration count depends on it."""

    system: PPE
    hierarchy: multigrid.Hierarchy


def build_preconditioner(config: Config, system: PPE) -> Preconditioner:
    """The multigrid preconditioner of `system` (not differentiated)."""
    system = jax.lax.stop_gradient(system)
    return Preconditioner(system, multigrid.build(config, system))


def empty_preconditioner(config: Config, dtype) -> Preconditioner:
    """Zeros of the shapes `build_preconditioner` returns for this config: a placeholder
    for a rollout's carry before its first build."""
    na, k = config.n_active, config.ppe_columns
    array = jax.ShapeDtypeStruct
    system = PPE(
        index=array((k, na), jnp.int32),
        weight=array((k, na), dtype),
        dirichlet=array((na,), jnp.bool_),
        diagonal=array((na,), dtype),
        rhs=array((na,), dtype),
        cell=array((na, 2), jnp.int32),
        needed=array((), jnp.int32),
    )
    shapes = jax.eval_shape(functools.partial(build_preconditioner, config), system)
    return jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)


def preconditioner(config: Config, system: PPE, built: Preconditioner | None = None) -> Callable:
    """r -> M r for CG: Jacobi, M = D^-1, or one multigrid V-cycle (jaxmps.core.multigrid) of
    `built` (by default built from `system`), both fixed symmetric positive definite
    operators built from a non-differentiated system."""
    if not config.multigrid:
        inv_diag = 1.0 / system.diagonal
        return lambda r: inv_diag * r
    built = build_preconditioner(config, system) if built is None else built
    product = matvec(built.system)
    return lambda r: multigrid.precondition(
        config, built.hierarchy, product, built.system.diagonal, r
    )


def solve(
    config: Config, system: PPE, x0: jnp.ndarray, built: Preconditioner | None = None
) -> tuple[jnp.ndarray, SolveInfo]:
    """p = A^-1 b by PCG warm-started from x0, differentiable through the implicit adjoint.
    `built`: the multigrid preconditioner to use (by default built from `system`).

    `lax.custom_linear_solve(symmetric=True)` differentiates by solving A^T lambda = g = A lambda
    with the same CG (from lambda = 0: the previous pressure is no guess for the adjoint),
    which is valid because A is symmetric and the solves are converged to the same tolerance.
    Config.solver picks the CG: `pcg` or `jax_cg`, which is wrapped here rather than
    differentiated through its own custom_linear_solve, whose adjoint solve starts from the
    forward start x0 (docs/decisions.md).
    """
    tol = config.tolerance
    x0 = jax.lax.stop_gradient(jnp.where(system.dirichlet, 0.0, x0))
    precondition = preconditioner(config, jax.lax.stop_gradient(system), built)
    cg = jax_cg if config.ppe.solver == "jax" else pcg

    def run(matvec, b):
        return cg(matvec, b, x0, precondition, tol, config.ppe.cg_maxiter)

    def run_adjoint(matvec, b):  # the adjoint variable has other units: start from zero
        return cg(matvec, b, jnp.zeros_like(b), precondition, tol, config.ppe.cg_maxiter)

    return jax.lax.custom_linear_solve(
        matvec(system),
        system.rhs,
        run,
        transpose_solve=run_adjoint,
        symmetric=True,
        has_aux=True,
    )
