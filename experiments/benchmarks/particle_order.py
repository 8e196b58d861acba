"""What the storage order of the particles costs the step (memory locality), paired in one process.

    python -m experiments.benchmarks.particle_order [--size 7k] [--method sun] [--rounds 6]
        [--steps 20]
        [--tag NAME]

The issue list of optimisations names "particle reordering by cell for memory locality". This
bounds what it could give: from the dam break after 20 steps (`bench.make_scene`), the same
state with its fluid rows (a) as the scene stores them (a lattice, column by column), (b) in
a random order (the worst a long, mixing run could reach) and (c) sorted by their l0 cell row
by row (what a reordering would restore). One compiled `rollout_steps` chunk runs all three,
alternating, the order reversed every other round. Walls and dummies keep their rows (their
indices are part of the static Config). Writes results/particle_order_<size>_<method>[_TAG]
.{md,csv}: the median ms per step, the median per-round ratio to (a), the CG iterations.
"""

from __future__ import annotations

import argparse
import importlib
import time

import jax
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.common import make_scene
from jaxmps.driver.rollout import run_steps

step_module = importlib.import_module("jaxmps.core.step")  # the package exports the function `step`


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="7k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    scene = make_scene(args.size, args.method)
    config = scene.config
    state, _ = run_steps(config, scene.params, scene.state, 20)
    nf, n = config.n_fluid, config.n_total
    x = np.asarray(state.position)
    rest = np.arange(nf, n)
    shuffled = np.concatenate([np.random.default_rng(0).permutation(nf), rest])
    cell = np.floor((x[:nf] - np.asarray(config.domain_lo)) / config.l0).astype(np.int64)
    by_cell = np.concatenate([np.lexsort((cell[:, 0], cell[:, 1])), rest])
    orders = {"scene order": np.arange(n), "random": shuffled, "sorted by cell": by_cell}

    def permuted(p):
        return state.replace(
            position=state.position[p], velocity=state.velocity[p], pressure=state.pressure[p]
        )

    states = [permuted(p) for p in orders.values()]
    chunk = jax.jit(lambda p, s: step_module.rollout_steps(config, p, s, args.steps))
    chunk = chunk.lower(scene.params, state).compile()
    results = [jax.block_until_ready(chunk(scene.params, s)) for s in states]
    times = np.zeros((args.rounds, len(states)))
    for r in range(args.rounds):
        for k in range(len(states)) if r % 2 == 0 else reversed(range(len(states))):
            t0 = time.perf_counter()
            jax.block_until_ready(chunk(scene.params, states[k]))
            times[r, k] = (time.perf_counter() - t0) / args.steps
    rows = [
        dict(
            order=name,
            size=args.size,
            method=args.method,
            fluid=nf,
            ms_per_step=1e3 * float(np.median(times[:, k])),
            min_ms=1e3 * float(times[:, k].min()),
            ratio_to_scene_order=float(np.median(times[:, k] / times[:, 0])),
            cg=float(np.mean(np.asarray(results[k][1].cg_iterations))),
        )
        for k, name in enumerate(orders)
    ]
    name = f"particle_order_{args.size}_{args.method}" + (f"_{args.tag}" if args.tag else "")
    write_table(name, rows)


if __name__ == "__main__":
    main()
