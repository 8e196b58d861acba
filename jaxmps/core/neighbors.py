"""Fixed-capacity cell list and a dense (N_active, K) neighbour table.

Two cell links share one implementation (Config.neighbor_search):
- "cell", the traditional one (Koshizuka & Oka): cells of size r_s = search radius; the
  neighbours of a particle lie in its 3 x 3 block of cells;
- "fine" (Sun et al.): cells of size l0; only the cells that a circle of radius r_s around a
  point of the particle's cell can reach (69 cells of area l0^2 for r_s = 3.6 l0, against
  9 r_s^2 = 117 l0^2 for the 3 x 3 block).
Cells are numbered row by row (id = cy * ncx + cx), so after sorting particles by cell id the
cells of one stencil row are contiguous in the sorted order: each particle scans one contiguous
range per stencil row (at most its row capacity), keeps the particles with 0 < |r_ij| < r_s,
and packs them into K columns. (Sun et al. also visit each pair once and write it to both
particles; in this gather-only vectorised form every particle gathers its own row instead,
which avoids scatters, the slow operation on XLA's CPU backend.)

Only fluid and wall particles (the first n_active rows) get a row of the table; every particle,
dummies included, can appear as a neighbour. Nothing is dropped silently: a row range longer
than `row_capacity`, a particle with more than K neighbours and a particle outside the domain
set bits of the returned error flag, and the observed maxima are returned so the host can size
the capacities.
"""

from __future__ import annotations

import functools
import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxmps.core import fusion
from jaxmps.core.config import Config
from jaxmps.core.flags import Flag


class NeighborTable(NamedTuple):
    """index (n_active, K) int32: neighbour ids, padded with the row's own id;
    mask (n_active, K) bool: which columns are real neighbours;
    count (n_active,) int32: neighbours within the search radius (may exceed K on overflow);
    near_index, near_mask (n_active, Kn): the near table, the neighbours within
    Config.near_radius in the first Kn = Config.near_columns columns (the table itself when
    Kn = K)."""

    index: jnp.ndarray
    mask: jnp.ndarray
    count: jnp.ndarray
    near_index: jnp.ndarray
    near_mask: jnp.ndarray


class SearchStats(NamedTuple):
    flags: jnp.ndarray  # int32 error bits
    max_count: jnp.ndarray  # largest neighbour count seen
    max_row: jnp.ndarray  # row_capacity the fullest stencil row needs
    max_near: jnp.ndarray  # largest near-table count seen (near_neighbors it needs)


def compact_columns(mask: jnp.ndarray, capacity: int) -> jnp.ndarray:
    """Column of the s-th True entry of each row of mask (n, K), s < capacity: (capacity, n)
    int32, K where a row has fewer. Rows with more than `capacity` keep their first ones
    (the caller checks the counts: nothing may be dropped silently).

    A gather-only stream compaction: each row's mask is packed into 32-bit words, and slot s
    takes the lowest set bit of the first non-empty word (its index = popcount(low - 1),
    low = m & -m) and clears it (m & (m - 1)). A scatter of the columns into their slots
    (cumsum of the mask) does the same, several times slower on XLA:CPU (docs/decisions.md).
    """
    n, k = mask.shape
    one = jnp.uint32(1)
    words = []
    for c0 in range(0, k, 32):
        part = mask[:, c0 : c0 + 32].astype(jnp.uint32)
        bits = jnp.left_shift(one, jnp.arange(part.shape[1], dtype=jnp.uint32))
        words.append(jnp.sum(part * bits, axis=1, dtype=jnp.uint32))

    def take_lowest(words, _):
        column = jnp.full((n,), k, jnp.int32)
        taken = jnp.zeros((n,), bool)
        left = []
        for j, m in enumerate(words):
            here = ~taken & (m != 0)
            low = m & (~m + one)
            bit = jax.lax.population_count(low - one).astype(jnp.int32)
            column = jnp.where(here, bit + 32 * j, column)
            left.append(jnp.where(here, m & (m - one), m))
            taken = taken | here
        return tuple(left), column

    # a scan, not a Python loop: the unrolled slots made the step's compile 5x longer
    return jax.lax.scan(take_lowest, tuple(words), None, length=capacity)[1]


def cell_coordinates(config: Config, position: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Integer cell coordinates (N, 2), clipped into the grid, and an out-of-domain mask."""
    lo = jnp.asarray(config.domain_lo, dtype=position.dtype)
    shape = jnp.asarray(config.grid_shape)
    raw = jnp.floor((position - lo) / config.cell_size)
    outside = jnp.any((raw < 0) | (raw >= shape) | ~jnp.isfinite(position), axis=1)
    cell = jnp.clip(jnp.nan_to_num(raw, nan=0.0), 0, shape - 1).astype(jnp.int32)
    return cell, outside


def parked(config: Config, position: jnp.ndarray) -> jnp.ndarray:
    """(n_fluid,) the fluid particles outside the cell grid: escaped, and parked where they
    left (no neighbours, at rest, in no sum; step.py, Config.escape_limit)."""
    return cell_coordinates(config, position[: config.n_fluid])[1]


def escaped_too_many(config: Config, outside: jnp.ndarray) -> jnp.ndarray:
    """Whether the particles outside the grid stop the run: a wall or dummy particle, or more
    fluid particles than Config.escape_limit of the fluid (fewer are parked: step.py)."""
    limit = int(config.limits.escape_limit * config.n_fluid)
    fluid = jnp.sum(outside[: config.n_fluid], dtype=jnp.int32)
    return (fluid > limit) | jnp.any(outside[config.n_fluid :])


def build(
    config: Config, position: jnp.ndarray, actual: jnp.ndarray | None = None
) -> tuple[NeighborTable, SearchStats]:
    """Neighbour table of the active particles for positions (N, 2), radius config.search_radius.
    `actual`: where the particles are, when `position` is a search origin ahead of them
    (step._ahead); the out-of-domain check looks there (default: position)."""
    ncx, ncy = config.grid_shape
    n_cells = ncx * ncy
    stencil = config.stencil
    caps = config.row_capacities()
    widest = max(2 * h + 1 for _, h in stencil)
    k_max = config.capacity.max_neighbors
    r2 = config.search_radius**2

    cell, outside = cell_coordinates(config, position)
    if actual is not None:
        outside = cell_coordinates(config, actual)[1]
    cid = cell[:, 1] * ncx + cell[:, 0]
    # an escaped fluid particle (outside the grid: `parked`) is sorted after every cell and
    # counted in none, so that no cell's slice holds it, and its own row stays empty
    parked = outside.at[config.n_fluid :].set(False)
    order = jnp.argsort(jnp.where(parked, n_cells, cid)).astype(jnp.int32)
    # cell_start[c] = first sorted slot of cell c; cell_start[n_cells] = N (from the counts,
    # cheaper than a searchsorted of every cell)
    one = jnp.where(parked, jnp.int32(0), jnp.int32(1))
    counts = jnp.zeros((n_cells,), jnp.int32).at[cid].add(one, mode=fusion.IN_BOUNDS)
    cell_start = jnp.concatenate([jnp.zeros((1,), jnp.int32), jnp.cumsum(counts, dtype=jnp.int32)])
    pad = max(caps)
    padded_order = jnp.concatenate([order, jnp.zeros((pad,), jnp.int32)])
    # the positions in sorted order, by component: a stencil row's candidates are then one
    # contiguous slice of each, not a gather
    padded_xy = [
        jnp.concatenate([fusion.take(position[:, k], order), jnp.zeros((pad,), position.dtype)])
        for k in range(2)
    ]

    def rows_of(i, ci, alone):
        """Neighbours of particle i (cell coordinates ci; none when `alone`) -> (index (K,),
        mask, count, max_row)."""
        xi = position[i]
        cx, cy = ci[0], ci[1]
        cand, cand_x, cand_y, valid, need, overflow = [], [], [], [], [], []
        for (dy, half), cap in zip(stencil, caps, strict=True):
            x_lo = jnp.maximum(cx - half, 0)
            x_hi = jnp.minimum(cx + half, ncx - 1)
            row = cy + dy
            row_ok = (row >= 0) & (row < ncy)
            row_c = jnp.clip(row, 0, ncy - 1)
            start = fusion.take(cell_start, row_c * ncx + x_lo)
            end = fusion.take(cell_start, row_c * ncx + x_hi + 1)
            n_in = jnp.where(row_ok, end - start, 0)
            slots = jnp.arange(cap)
            cand.append(jax.lax.dynamic_slice(padded_order, (start,), (cap,)))
            cand_x.append(jax.lax.dynamic_slice(padded_xy[0], (start,), (cap,)))
            cand_y.append(jax.lax.dynamic_slice(padded_xy[1], (start,), (cap,)))
            valid.append(slots < jnp.minimum(n_in, cap))
            # the row capacity this row would need, in units of the widest row's
            need.append(n_in if 2 * half + 1 == widest else -(-n_in * widest // (2 * half + 1)))
            overflow.append(n_in > cap)
        cand = jnp.concatenate(cand)
        valid = jnp.concatenate(valid)
        rx = jnp.concatenate(cand_x) - xi[0]
        ry = jnp.concatenate(cand_y) - xi[1]
        dist2 = rx * rx + ry * ry
        hit = valid & (dist2 < r2) & (cand != i) & ~alone
        count = jnp.sum(hit, dtype=jnp.int32)
        column = compact_columns(hit[None, :], k_max)[:, 0]  # gathers, not a scatter
        mask = column < hit.shape[0]
        index = jnp.where(mask, fusion.take(cand, jnp.where(mask, column, 0)), i)
        return index, mask, count, jnp.max(jnp.stack(need)), jnp.any(jnp.stack(overflow))

    # equal blocks of at most block_size rows, the last row repeated to fill the last one:
    # lax.map runs a remainder block as a separate vmap, which can cost more than the rest of
    # the search (docs/decisions.md)
    n = config.n_active
    blocks = -(-n // config.search.block_size)
    batch = -(-n // blocks)
    ids = jnp.minimum(jnp.arange(blocks * batch, dtype=jnp.int32), n - 1)
    index, mask, count, row_need, row_overflow = jax.tree_util.tree_map(
        lambda a: a[:n],
        jax.lax.map(lambda a: rows_of(*a), (ids, cell[ids], parked[ids]), batch_size=batch),
    )
    max_count = jnp.max(count)
    max_row = jnp.max(row_need)
    near_index, near_mask, near_count = near_table(config, position, index, mask)
    max_near = jnp.max(near_count)
    flags = (
        jnp.where(jnp.any(row_overflow), Flag.CELL_OVERFLOW, 0)
        | jnp.where(max_count > k_max, Flag.NEIGHBOR_OVERFLOW, 0)
        | jnp.where(escaped_too_many(config, outside), Flag.OUT_OF_DOMAIN, 0)
        | jnp.where(max_near > config.near_columns, Flag.NEAR_OVERFLOW, 0)
    ).astype(jnp.int32)
    table = NeighborTable(index, mask, count, near_index, near_mask)
    return table, SearchStats(flags, max_count, max_row, max_near)


def near_table(
    config: Config, position: jnp.ndarray, index: jnp.ndarray, mask: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """(near_index, near_mask (n_active, Kn), near_count (n_active,)): the columns of the
    table (index, mask) built at `position` whose neighbour lies within r_n = Config.near_radius
    = (re_density + skin) l0, packed in their order into Kn = Config.near_columns columns.

    Exact for the same steps as the table: while no particle has moved more than skin/2 from
    `position`, every pair now closer than re_density l0 was closer than r_n there. With
    Kn = K it is the table itself. A row with more than Kn keeps its first Kn (the caller
    flags Flag.NEAR_OVERFLOW from near_count: nothing is dropped silently)."""
    n = index.shape[0]
    r = [fusion.take(position[:, k], index) - position[:n, None, k] for k in range(config.dim)]
    near = mask & (functools.reduce(operator.add, [rk * rk for rk in r]) < config.near_radius**2)
    count = jnp.sum(near, axis=1, dtype=jnp.int32)
    k, kn = index.shape[1], config.near_columns
    if kn >= k:
        return index, mask, count
    column = compact_columns(near, kn).T  # (n_active, Kn), K where a row has fewer
    kept = column < k
    rows = jnp.arange(index.shape[0], dtype=index.dtype)[:, None]
    picked = fusion.take(index.ravel(), rows * k + jnp.where(kept, column, 0))
    return jnp.where(kept, picked, rows), kept, count
