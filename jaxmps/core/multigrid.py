"""Geometric-aggregation multigrid preconditioner for the PPE.

Jacobi-preconditioned CG on the MPS pressure Laplacian needs O(sqrt(kappa)) = O(H/l0)
iterations (H the water depth): 75 at 1k fluid particles, 160 at 5k, 300 at 20k. This module
builds, once per solve, a hierarchy whose V-cycle is used as the CG preconditioner M ~ A^-1 so
that the iteration count no longer grows with resolution.

Aggregation (unsmoothed, Vanek/Notay style, but geometric so every coarse level is a grid):
the free (non-Dirichlet) unknowns are grouped by the square cell of size `mg_cell` l0 that
holds the particle; P is the piecewise-constant prolongation (P_iI = 1 if particle i is free
and lies in cell I). The coarse operator is the Galerkin product

    A_1 = P^T A P,   (A_1)_IJ = sum_{i in I} sum_{j in J} A_ij,

stored as a 3 x 3 stencil on the cell grid: with mg_cell >= re_laplacian every MPS coupling
joins the same or a neighbouring cell. The Neumann wall couplings (through a dummy particle, up
to about twice that distance) can reach two cells; those, and any coupling beyond the stencil,
are lumped: a lumped coupling's -W leaves the off-diagonal and +W goes to both diagonals, which
adds W (e_I + e_J)(e_I + e_J)^T >= 0, so A_1 stays symmetric positive definite. Further levels
aggregate 2 x 2 cells, A_{l+1} = P_l^T A_l P_l (an einsum with a fixed 0/1 tensor), until at
most `mg_coarsest` cells are left; that level is inverted densely.

The preconditioner is one symmetric V-cycle: damped Jacobi (weight omega) before and after each
coarse correction, the same number of sweeps each side, an exact coarsest solve. Each coarse
correction is scaled by alpha = Config.mg_overcorrection (x += alpha P e; 1.6 by default, the
over-correction long used with piecewise-constant aggregation): that P gives a Galerkin
operator too stiff for smooth errors, so the plain correction undershoots, the more so the more
levels there are. Measured: CG iterations grow 18 -> 26 from 1k to 80k fluid particles with
it, 21 -> 42 without. Scaling a coarse matrix by 1/alpha keeps it SPD. Every level
matrix is a weakly diagonally dominant M-matrix (Galerkin aggregation keeps row sums
non-negative and off-diagonals non-positive), so omega <= 1 smoothing converges in the energy
norm and the V-cycle is a fixed symmetric positive definite operator: what CG (and its adjoint
through `lax.custom_linear_solve(symmetric=True)`) needs. It only changes how fast CG
converges, not what it converges to.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps.core import fusion
from jaxmps.core.config import Config

STENCIL = 3  # coarse couplings to offsets -1..1 in each direction (a 5 x 5 stencil takes the
# same CG iterations with 25 rather than 9 gathers per V-cycle: docs/decisions.md)
_R = STENCIL // 2
_LUMPED, _NONE = STENCIL**2, STENCIL**2 + 1  # codes of a coupling beyond the stencil, of none


class Hierarchy(NamedTuple):
    """cell (n_active,) int32: level-1 cell of each unknown (n_cells for Dirichlet rows);
    coupling (9, n_active): the rows of A P by coarse offset (zero on Dirichlet rows);
    neighbor_cell (9, n_active) int32: where row i reads the coarse value at each offset in
    the coarse grid padded by one cell;
    stencils: per grid level (3, 3, ny, nx) couplings S[a, b, y, x] of cell (y, x) to
    (y + a - 1, x + b - 1) (offsets first: each offset plane is contiguous);
    coarsest_inverse (m, m): the dense inverse of the last level."""

    cell: jnp.ndarray
    coupling: jnp.ndarray
    neighbor_cell: jnp.ndarray
    stencils: tuple
    coarsest_inverse: jnp.ndarray


def grid_shapes(config: Config) -> tuple[tuple[int, int], ...]:
    """(ny, nx) of every grid level: cells of mg_cell l0, then halved (rounded up) until at
    most mg_coarsest cells remain."""
    size = config.ppe.mg_cell * config.l0
    nx, ny = (
        max(1, math.ceil((h - lo) / size))
        for lo, h in zip(config.domain_lo, config.domain_hi, strict=True)
    )
    shapes = [(ny, nx)]
    while ny * nx > config.ppe.mg_coarsest and (ny > 1 or nx > 1):
        ny, nx = -(-ny // 2), -(-nx // 2)
        shapes.append((ny, nx))
    return tuple(shapes)


def particle_cells(config: Config, position: jnp.ndarray) -> jnp.ndarray:
    """Level-1 cell coordinates (n, 2) as (cy, cx), clipped into the grid."""
    ny, nx = grid_shapes(config)[0]
    lo = jnp.asarray(config.domain_lo, position.dtype)
    c = jnp.floor((position - lo) / (config.ppe.mg_cell * config.l0))
    c = jnp.nan_to_num(c, nan=0.0, posinf=0.0, neginf=0.0).astype(jnp.int32)
    return jnp.stack([jnp.clip(c[:, 1], 0, ny - 1), jnp.clip(c[:, 0], 0, nx - 1)], axis=1)


@functools.cache
def _coarsening_tensor() -> np.ndarray:
    """M[sy, sx, a, b, A, B] = 1 when the fine cell (2Y + sy, 2X + sx) coupled at offset
    (a - 1, b - 1) lands in the coarse cell at offset (A - 1, B - 1) of (Y, X)."""
    m = np.zeros((2, 2, STENCIL, STENCIL, STENCIL, STENCIL))
    for sy in range(2):
        for sx in range(2):
            for a in range(STENCIL):
                for b in range(STENCIL):
                    m[sy, sx, a, b, (sy + a - _R) // 2 + _R, (sx + b - _R) // 2 + _R] = 1.0
    return m


@functools.cache
def _inside(ny: int, nx: int) -> np.ndarray:
    """(3, 3, ny, nx) mask: the offset (a - 1, b - 1) of cell (y, x) lands inside the grid."""
    a, b, y, x = np.meshgrid(
        np.arange(STENCIL), np.arange(STENCIL), np.arange(ny), np.arange(nx), indexing="ij"
    )
    ty, tx = y + a - _R, x + b - _R
    return (ty >= 0) & (ty < ny) & (tx >= 0) & (tx < nx)


def coarsen(stencil: jnp.ndarray, shape: tuple[int, int]) -> jnp.ndarray:
    """Galerkin 2 x 2 aggregation P^T S P of a grid stencil (3, 3, ny, nx) to `shape`."""
    ny, nx = stencil.shape[2:]
    cy, cx = shape
    stencil = stencil * jnp.asarray(_inside(ny, nx), stencil.dtype)  # no couplings off the grid
    s = jnp.pad(stencil, ((0, 0), (0, 0), (0, 2 * cy - ny), (0, 2 * cx - nx)))
    s = s.reshape(STENCIL, STENCIL, cy, 2, cx, 2)
    m = jnp.asarray(_coarsening_tensor(), stencil.dtype)
    return jnp.einsum("abysxt,stabAB->AByx", s, m)


def grid_apply(stencil: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """(S x)[y, x] = sum_ab S[y, x, a, b] x[y + a - 1, x + b - 1] (zero outside the grid)."""
    ny, nx = x.shape
    xp = jnp.pad(x, _R)
    out = jnp.zeros_like(x)
    for a in range(STENCIL):
        for b in range(STENCIL):
            out = out + stencil[a, b] * xp[a : a + ny, b : b + nx]
    return out


def _centre(stencil: jnp.ndarray) -> jnp.ndarray:
    """The diagonal of a level, 1 for empty cells (no free unknown: identity rows)."""
    d = stencil[_R, _R]
    return jnp.where(d > 0, d, 1.0)


def _dense(stencil: jnp.ndarray) -> jnp.ndarray:
    """The (m, m) matrix of a grid stencil, m = ny nx (row-major cells)."""
    ny, nx = stencil.shape[2:]
    m = ny * nx
    a, b, y, x = np.meshgrid(
        np.arange(STENCIL), np.arange(STENCIL), np.arange(ny), np.arange(nx), indexing="ij"
    )
    ty, tx = y + a - _R, x + b - _R
    inside = _inside(ny, nx)
    # every (row, column) pair comes from at most one stencil entry: place them by a gather
    # from a static map rather than by a scatter-add
    source = np.full(m * m, stencil.size, np.int32)
    source[((y * nx + x) * m + ty * nx + tx)[inside]] = np.flatnonzero(inside.ravel())
    entries = jnp.concatenate([stencil.ravel(), jnp.zeros(1, stencil.dtype)])
    dense = entries[source].reshape(m, m)
    empty = stencil[_R, _R].reshape(m) <= 0
    return dense + jnp.diag(jnp.where(empty, 1.0, 0.0).astype(stencil.dtype))


def spd_inverse(a: jnp.ndarray) -> jnp.ndarray:
    """A^-1 of a small symmetric positive definite matrix by Gauss-Jordan elimination
    without pivoting (stable for SPD matrices: every pivot is a Schur complement's diagonal,
    > 0). For k = 1..m, with p = A_kk:
        A_kj <- A_kj / p (j != k),  A_kk <- 1/p,
        A_ij <- A_ij - A_ik A_kj / p,  A_ik <- -A_ik / p   (i != k).
    Written as a `fori_loop` of rank-one updates rather than `jnp.linalg.inv`: inside the
    step a LAPACK call stalls XLA:CPU's concurrent execution of the step's other work
    (docs/decisions.md)."""
    m = a.shape[0]
    eye = jnp.eye(m, dtype=a.dtype)

    def eliminate(k, a):
        p = a[k, k]
        col = jnp.where(jnp.arange(m) == k, 0.0, a[:, k])
        row = jnp.where(jnp.arange(m) == k, 1.0, a[k]) / p
        a = a - col[:, None] * row[None, :]
        a = jnp.where(eye[k][None, :] > 0, -col[:, None] / p, a)  # column k
        return jnp.where(eye[k][:, None] > 0, row[None, :], a)  # row k

    return jax.lax.fori_loop(0, m, eliminate, a)


def build(config: Config, system) -> Hierarchy:
    """The hierarchy of the PPE `system` (pressure.PPE, its `cell` from `particle_cells`)."""
    shapes = grid_shapes(config)
    ny, nx = shapes[0]
    n_cells = ny * nx
    free = ~system.dirichlet
    cyx = system.cell
    cell = jnp.where(free, cyx[:, 0] * nx + cyx[:, 1], n_cells)
    # A P by rows: coupling[o, i] = sum of A_ij over the free j in the cell at offset o
    # from i's cell (the diagonal in o = centre); a coupling beyond the stencil is lumped
    # into the coarse diagonal only (see the module docstring)
    j = system.index  # (K, n_active)
    couple = system.weight != 0  # the assembly zeroed every coupling of a Dirichlet row or column
    # the cell offsets by component, (K, n) planes rather than a (K, n, 2) block reduced over
    # its minor axis of 2 (bit-identical, faster on XLA:CPU)
    dy, dx = (fusion.take(cyx[:, c], j) - cyx[None, :, c] for c in range(2))
    in_stencil = (jnp.abs(dy) <= _R) & (jnp.abs(dx) <= _R)
    slot = (dy + _R) * STENCIL + (dx + _R)
    centre = _R * STENCIL + _R
    # one code per coupling: its stencil slot, LUMPED beyond the stencil, NONE if it does
    # not couple two free unknowns; written once, then summed slot by slot (dense
    # reductions: a segment_sum of the (K, n) couplings is a scatter, slow on XLA:CPU)
    (code,) = fusion.materialised(jnp.where(couple, jnp.where(in_stencil, slot, _LUMPED), _NONE))
    sums = []  # by slot, the lumped ones last: one pass over the K columns per slot
    for o in range(_LUMPED + 1):
        total = jnp.zeros_like(system.diagonal)
        for k in range(code.shape[0]):
            total = total + jnp.where(code[k] == o, system.weight[k], 0.0)
        sums.append(total)
    sums = jnp.stack(sums)
    coupling = jnp.where(free[None, :], (-sums[:_LUMPED]).at[centre].add(system.diagonal), 0.0)
    lump = sums[_LUMPED]
    # level 1: A_1 = P^T (A P), summed over the rows of each cell
    s1 = fusion.segment_sum(coupling.at[centre].add(lump).T, cell, n_cells + 1)
    stencils = [s1[:n_cells].T.reshape(STENCIL, STENCIL, ny, nx)]
    # where row i finds the coarse value at offset o: the grid padded by one cell on each side
    a, b = np.divmod(np.arange(STENCIL**2), STENCIL)
    neighbor_cell = (cyx[None, :, 0] + a[:, None]) * (nx + 2 * _R) + cyx[None, :, 1] + b[:, None]
    for shape in shapes[1:]:
        stencils.append(coarsen(stencils[-1], shape))
    inverse = spd_inverse(_dense(stencils[-1]))
    return Hierarchy(cell, coupling, neighbor_cell.astype(jnp.int32), tuple(stencils), inverse)


def _grid_vcycle(config: Config, h: Hierarchy, level: int, r: jnp.ndarray) -> jnp.ndarray:
    """Approximate S_level^-1 r on a grid level (r of shape (ny, nx))."""
    stencil = h.stencils[level]
    if level == len(h.stencils) - 1:
        return (h.coarsest_inverse @ r.ravel()).reshape(r.shape)
    omega, sweeps = config.ppe.mg_omega, config.ppe.mg_sweeps
    diag = _centre(stencil)
    x = omega * r / diag
    for _ in range(sweeps - 1):
        x = x + omega * (r - grid_apply(stencil, x)) / diag
    res = r - grid_apply(stencil, x)
    cy, cx = h.stencils[level + 1].shape[2:]
    ny, nx = r.shape
    rc = jnp.pad(res, ((0, 2 * cy - ny), (0, 2 * cx - nx))).reshape(cy, 2, cx, 2).sum((1, 3))
    ec = config.ppe.mg_overcorrection * _grid_vcycle(config, h, level + 1, rc)
    x = x + jnp.repeat(jnp.repeat(ec, 2, axis=0), 2, axis=1)[:ny, :nx]
    for _ in range(sweeps):
        x = x + omega * (r - grid_apply(stencil, x)) / diag
    return x


def precondition(config: Config, h: Hierarchy, matvec, diagonal, r: jnp.ndarray) -> jnp.ndarray:
    """z = M r: one symmetric V-cycle from the particles (level 0) down to the dense level.

        x1 = omega D^-1 r,  res = r - A x1,  e = V(P^T res),  x2 = x1 + P e,
        z  = x2 + omega D^-1 (res - (A P) e)

    The last residual r - A x2 = res - (A P) e uses the stored rows of A P (9 gathers from
    the small coarse vector) instead of a second matvec with A.
    """
    ny, nx = h.stencils[0].shape[2:]
    omega = config.ppe.mg_omega
    x = omega * r / diagonal
    res = r - matvec(x)
    rc = fusion.segment_sum(res, h.cell, ny * nx + 1)
    rc = rc[:-1].reshape(ny, nx)
    ec = config.ppe.mg_overcorrection * _grid_vcycle(config, h, 0, rc)
    padded = jnp.pad(ec, _R).ravel()
    # P e is the centre gather of A P e, zero on Dirichlet rows (rather than one more gather
    # from a concatenated copy of e; the same values up to the compiler's contraction of
    # multiply-adds)
    centre = _R * STENCIL + _R
    pe = fusion.take(padded, h.neighbor_cell[centre])
    x = x + jnp.where(h.cell < ny * nx, pe, 0.0)
    ape = jnp.zeros_like(r)
    for o in range(STENCIL**2):
        e_o = pe if o == centre else fusion.take(padded, h.neighbor_cell[o])
        ape = ape + h.coupling[o] * e_o
    return x + omega * (res - ape) / diagonal
