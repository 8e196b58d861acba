"""A/B timing of the PPE solve alone, alternating Config variants in one process.

    python -m experiments.benchmarks.solve_ab [--size 5k] [--rounds 15] [--repeats 5]
        [--variants '{}' '{"mg_overcorrection": 1.0}'] [--tag NAME]

Runs the sun dam break (`bench.make_scene`, multigrid) for 20 steps, captures the PPE that
the next step hands to `pressure.solve` (`bench.capture_system`: the step's own system and
warm start) and compiles `pressure.solve` once per variant (the variant's options replace
those of the scene's Config). Every round times `--repeats` warm-started solves of each
variant, one after the other, so that the machine's drift (2x within minutes,
docs/performance.md) enters each round's ratio to the first variant as little as possible. All
variants solve the same system to the same tolerance; the table also gives the iterations and
the largest difference of the solution from the first variant's, relative to max |p|.

Writes results/solve_ab[_TAG].{md,csv}: one row per variant with the median and minimum ms per
solve, CG iterations, ms per iteration and the median of the per-round ratios.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.common import capture_system, make_scene
from jaxmps.core import pressure
from jaxmps.driver.rollout import run_steps


def captured_system(size: str, method: str = "sun"):
    """(config, PPE, warm start) that the dam break's step 21 hands to `pressure.solve`."""
    s = make_scene(size, method, preconditioner="multigrid")
    state, _ = run_steps(s.config, s.params, s.state, 20)
    system, x0 = capture_system(s.config, s.params, state)
    return s.config, system, x0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="5k")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--variants", nargs="+", default=["{}", '{"mg_overcorrection": 1.0}'])
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    config, system, x0 = captured_system(args.size)
    variants = [json.loads(v) for v in args.variants]
    solve_jit = jax.jit(pressure.solve, static_argnums=0)
    solves = [solve_jit.lower(config.replace(**v), system, x0).compile() for v in variants]
    times = np.zeros((args.rounds, len(variants)))
    for r in range(args.rounds):
        for k, solve in enumerate(solves):
            jax.block_until_ready(solve(system, x0))
            t0 = time.perf_counter()
            for _ in range(args.repeats):
                jax.block_until_ready(solve(system, x0))
            times[r, k] = 1e3 * (time.perf_counter() - t0) / args.repeats
    results = [solve(system, x0) for solve in solves]
    scale = float(np.max(np.abs(np.asarray(results[0][0]))))
    rows = []
    for k, (v, (p, info)) in enumerate(zip(variants, results, strict=True)):
        iterations = int(info.iterations)
        rows.append(
            dict(
                size=args.size,
                variant=json.dumps(v),
                unknowns=config.n_active,
                ms_per_solve=float(np.median(times[:, k])),
                min_ms=float(times[:, k].min()),
                cg_iterations=iterations,
                ms_per_iter=float(np.median(times[:, k])) / iterations,
                ratio_to_first=float(np.median(times[:, k] / times[:, 0])),
                max_dp_rel=float(np.max(np.abs(np.asarray(p - results[0][0])))) / scale,
                residual=float(info.residual),
            )
        )
    write_table("solve_ab" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
