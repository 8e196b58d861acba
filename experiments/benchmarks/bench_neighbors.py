"""Neighbour search: traditional cell link against the fine cell link, side by side.

    python -m experiments.benchmarks.bench_neighbors [--repeats 15]

Dam-break scenes of about 1k, 5k and 20k particles, positions jittered by up to 0.15 l0 (a
disordered, realistic state). For each search: compile time, median time of a jitted build
(after warm-up), candidates scanned per particle, and the ratio fine / cell, all measured in
this one process. Both searches are checked to give identical neighbour sets.
Writes experiments/benchmarks/results/bench_neighbors.{md,csv}.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxmps  # noqa: F401
from experiments import REFERENCE_METHOD
from experiments.benchmarks import write_table
from jaxmps import scenes
from jaxmps.core import neighbors

A = 0.146


def timed(fn, *args, repeats: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    compiled = jax.jit(fn, static_argnums=0).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args[1:]))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args[1:]))
        times.append(time.perf_counter() - t0)
    return compile_s, statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--resolutions", type=int, nargs="+", default=[14, 44, 92])
    args = ap.parse_args()
    rows = []
    rng = np.random.default_rng(0)
    for n in args.resolutions:
        base = scenes.dam_break(l0=A / n, method=REFERENCE_METHOD)
        c0 = base.config
        x = np.asarray(base.state.position).copy()
        x[: c0.n_fluid] += rng.uniform(-0.15, 0.15, size=(c0.n_fluid, 2)) * c0.l0
        x = jnp.asarray(x)
        result = {}
        for search in ("cell", "fine"):
            s = scenes.dam_break(l0=A / n, method=REFERENCE_METHOD, neighbor_search=search)
            c = s.config.replace(row_capacity=int(s.config.capacity.row_capacity * 1.3))
            compile_s, run_s = timed(neighbors.build, c, x, repeats=args.repeats)
            table, stats = jax.jit(neighbors.build, static_argnums=0)(c, x)
            assert int(stats.flags) == 0
            result[search] = (table, run_s)
            rows.append(
                dict(
                    particles=c.n_total,
                    search=search,
                    candidates=sum(c.row_capacities()),
                    K=c.capacity.max_neighbors,
                    compile_s=compile_s,
                    ms_per_build=1e3 * run_s,
                    ratio_to_cell=run_s / result["cell"][1],
                )
            )
            print(rows[-1], flush=True)
        a, b = result["cell"][0], result["fine"][0]
        same = all(
            set(np.asarray(a.index)[i][np.asarray(a.mask)[i]])
            == set(np.asarray(b.index)[i][np.asarray(b.mask)[i]])
            for i in range(a.index.shape[0])
        )
        assert same, "fine and cell searches disagree"
    write_table("bench_neighbors", rows)


if __name__ == "__main__":
    main()
