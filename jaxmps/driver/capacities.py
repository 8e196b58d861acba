"""Fixed capacities of the neighbour search and the PPE, and how they are sized and grown.

Every array of a step has a static shape: the particles one row range of the search stencil
may hold (`row_capacity`), the neighbours of a particle (`max_neighbors`, K), the near table's
columns (`near_neighbors`) and a PPE row's couplings (`ppe_neighbors`). A step never drops
what does not fit: it raises the capacity's flag (`jaxmps.core.flags`) and reports the need it saw.

- `size`: from a scene's initial state, with margins (every scene does this);
- `grow`: after an overflow, from the need seen (the driver then runs the chunk again);
- `fit`: from a forward pass, for a differentiated rollout, whose capacities cannot grow
  inside the run (exported as `jaxmps.fit_capacities`).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps.core import neighbors
from jaxmps.core.config import OPTIONAL_CAPACITIES, Config
from jaxmps.core.flags import CAPACITY, Flag, describe
from jaxmps.core.state import Params, State
from jaxmps.core.step import Diagnostics
from jaxmps.driver.rollout import run_steps


def size(
    config: Config, position: np.ndarray, margin: float = 1.3, ppe_margin: float = 1.2
) -> Config:
    """Row capacity, K, the near table and the PPE row columns from the initial configuration
    with a margin (the driver grows them further if a run overflows). The near table is sized
    like K, from the most neighbours within (re_density + skin) l0 (20 on a square lattice).
    The PPE bound is the most neighbours within re_laplacian l0 (dummies included): 28 on a
    square lattice; the 5k dam break needed 33 at t = 0.25 s, after the impact."""
    ncx, ncy = config.grid_shape
    cell = np.floor((position - np.asarray(config.domain_lo)) / config.cell_size).astype(int)
    if not np.all((cell >= 0) & (cell < np.asarray([ncx, ncy]))):
        raise ValueError("a particle of the initial state lies outside the domain")
    counts = np.bincount(cell[:, 1] * ncx + cell[:, 0], minlength=ncx * ncy).reshape(ncy, ncx)
    widths = [2 * h + 1 for _, h in config.stencil]
    widest = max(widths)
    bound = 1
    for w in set(widths):  # an upper bound on the need of every stencil row
        window = np.lib.stride_tricks.sliding_window_view(np.pad(counts, ((0, 0), (w, w))), w, 1)
        bound = max(bound, math.ceil(int(window.sum(-1).max()) * widest / w))
    probe = config.replace(row_capacity=bound, max_neighbors=len(config.stencil) * bound)
    search = jax.jit(neighbors.build, static_argnums=0)
    _, stats = search(probe, jnp.asarray(position))
    assert int(stats.flags) == 0, describe(int(stats.flags))
    _, coupled = search(
        probe.replace(skin=0.0, re_density=config.method.re_laplacian), jnp.asarray(position)
    )
    # a stencil row of the fine link holds ~9 particles on the lattice, and the first
    # disorder of a flow doubles that in some row (the sun dam break: 9 -> 18 by t = 0.02 s,
    # one regrowth and one recompile in every run); a count's fluctuation grows like its
    # square root, so the row margin is 3 sqrt(m) where that exceeds the relative margin
    row_need = int(stats.max_row)
    row_capacity = max(math.ceil(margin * row_need), row_need + math.ceil(3 * math.sqrt(row_need)))
    return config.replace(
        row_capacity=row_capacity + 2,
        max_neighbors=int(math.ceil(margin * int(stats.max_count))) + 2,
        ppe_neighbors=int(math.ceil(ppe_margin * int(coupled.max_count))) + 1,
        near_neighbors=int(math.ceil(margin * int(stats.max_near))) + 2,
    )


# overflow bit -> (the Diagnostics field with the need seen, the Config capacity it sizes)
GROWN = (
    (Flag.CELL_OVERFLOW, "max_row", "row_capacity"),
    (Flag.NEIGHBOR_OVERFLOW, "max_neighbors", "max_neighbors"),
    (Flag.PPE_OVERFLOW, "ppe_neighbors", "ppe_neighbors"),
    (Flag.NEAR_OVERFLOW, "near_neighbors", "near_neighbors"),
)


def grow(config: Config, flags: int, diag: Diagnostics) -> Config:
    """config with every capacity that overflowed (its bit in flags) grown to
    max(ceil(1.25 x the largest need seen in diag), ceil(1.5 x the capacity)); ppe_neighbors,
    whose columns every CG iteration walks, to max(ceil(1.2 x seen) + 1, capacity + 1)."""
    changes = {}
    for bit, seen_in, name in GROWN:
        if flags & bit:
            seen = int(np.max(np.asarray(getattr(diag, seen_in))))
            if name == "ppe_neighbors":
                changes[name] = max(math.ceil(1.2 * seen) + 1, config.ppe_columns + 1)
            else:  # near_neighbors may be None (the table itself): its columns in use
                current = config.near_columns if name == "near_neighbors" else config.setting(name)
                changes[name] = max(math.ceil(1.25 * seen), math.ceil(1.5 * current))
    return config.replace(**changes)


def fit(
    scene,
    n_steps: int,
    *,
    params: Params | None = None,
    state: State | None = None,
    margin: float = 1.2,
    max_tries: int = 6,
):
    """The scene with neighbour capacities sized from a forward pass of n_steps: row_capacity,
    max_neighbors and (when set) ppe_neighbors = ceil(margin x the largest seen) + 1, after
    growing them until the pass
    does not overflow. Use it before differentiating a long rollout, whose capacities cannot
    grow inside the run (an overflow there is an error flag, never a silent drop). Raises
    RuntimeError when another error (a particle leaving the domain, a NaN) stops the pass."""
    config = scene.config
    params = scene.params if params is None else params
    state = scene.state if state is None else state
    for _ in range(max_tries):
        _, diag = run_steps(config, params, state, n_steps)
        flags = int(np.bitwise_or.reduce(np.asarray(diag.flags)))
        overflow = flags & CAPACITY
        if flags & ~(overflow | Flag.CG_NOT_CONVERGED):
            raise RuntimeError(f"the forward pass failed: {describe(flags)}")
        if not overflow:
            sized = {
                name: math.ceil(margin * int(np.max(np.asarray(getattr(diag, seen_in))))) + 1
                for _, seen_in, name in GROWN
                if name not in OPTIONAL_CAPACITIES or config.setting(name) is not None
            }
            return dataclasses.replace(scene, config=config.replace(**sized))
        config = grow(config, overflow, diag)
    raise RuntimeError(f"capacities still overflow after {max_tries} forward passes")
