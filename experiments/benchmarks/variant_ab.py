"""Paired A/B of Config variants of the dam-break step, in one process, alternating chunks.

    python -m experiments.benchmarks.variant_ab '{"near_neighbors": null}' '{}' [--size 7k]
        [--method sun] [--rounds 10] [--steps 20] [--from-time T] [--tag NAME]

Each VARIANT is a JSON dict of Config fields that replace the scene's (`{}`: the scene as
built); its keys that start with "xla_" are XLA compiler options instead
(`'{"xla_cpu_experimental_ynn_fusion_type": ""}'`), and keys "flag:MODULE.NAME" set a module
attribute while the variant is traced, for code variants behind a temporary switch
(`'{"flag:jaxmps.core.fusion._PLAIN": false}' '{}'`: the code with `if _PLAIN:` in both forms,
the switch removed once the change is measured). Runs
`bench.make_scene(size, method)` for 20 steps (with `--from-time T`: through the host driver
to t = T, with the capacities that run grew, to time a developed flow), compiles one
`--steps`-step chunk per variant from
that state, and times every variant once per round, in reverse order on every other round,
so that the machine's drift (2x within minutes, docs/performance.md) enters each round's
ratio to the first variant as little as possible. This resolves effects of a few per cent
that separate processes (`step_ab.py`) cannot: three alternating-process rounds of the same code
read 0.65-1.31, the paired rounds here 0.85 ± 0.03 for a change whose ratio was 0.854. A null
A/B (the same code twice, 30 rounds) read 1.012 and five changes kept at 0.93-0.99x each gave
0.96-0.99x together (commit_ab.py): a single run resolves a few per cent at best, and the
winners of many single runs read high.
The largest position difference from the first variant
after the chunk (in l0) shows whether a variant changes the physics or only the rounding.

Writes results/variant_ab[_TAG].{md,csv}: one row per variant with the median and minimum
ms per step, the median of the per-round ratios to the first variant, CG iterations per step.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time

import jax
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.common import developed, make_scene
from jaxmps.driver.rollout import run_steps

step_module = importlib.import_module("jaxmps.core.step")  # the package exports the function `step`


def _set_flag(name: str, value):
    """Set the module attribute "package.module.NAME" to value; returns its old value."""
    module, attr = name.rsplit(".", 1)
    m = importlib.import_module(module)
    old = getattr(m, attr)
    setattr(m, attr, value)
    return old


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("variants", nargs="+")
    ap.add_argument("--size", default="7k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--from-time", type=float, default=None)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    scene = make_scene(args.size, args.method)
    if args.from_time is None:
        state, _ = run_steps(scene.config, scene.params, scene.state, 20)
    else:
        scene, _ = developed(scene, args.from_time)
        state = scene.state
    variants = [json.loads(v) for v in args.variants]
    chunks = []
    for v in variants:
        # keys starting with "xla_" are XLA compiler options, "flag:" module switches, the
        # rest Config fields
        options = {k: val for k, val in v.items() if k.startswith("xla_")}
        flags = {k[len("flag:") :]: val for k, val in v.items() if k.startswith("flag:")}
        fields = {k: val for k, val in v.items() if k not in options and not k.startswith("flag:")}
        config = scene.config.replace(**fields)
        saved = {name: _set_flag(name, val) for name, val in flags.items()}
        jax.clear_caches()  # no trace of another variant may be reused
        chunk = jax.jit(lambda p, s, c=config: step_module.rollout_steps(c, p, s, args.steps))
        chunks.append(chunk.lower(scene.params, state).compile(compiler_options=options or None))
        for name, val in saved.items():
            _set_flag(name, val)
    results = [jax.block_until_ready(c(scene.params, state)) for c in chunks]
    times = np.zeros((args.rounds, len(chunks)))
    for r in range(args.rounds):
        order = range(len(chunks)) if r % 2 == 0 else reversed(range(len(chunks)))
        for k in order:
            t0 = time.perf_counter()
            jax.block_until_ready(chunks[k](scene.params, state))
            times[r, k] = (time.perf_counter() - t0) / args.steps
    first = np.asarray(results[0][0].position)
    rows = []
    for k, (v, (final, diag)) in enumerate(zip(variants, results, strict=True)):
        rows.append(
            dict(
                variant=json.dumps(v),
                ms_per_step=1e3 * float(np.median(times[:, k])),
                min_ms=1e3 * float(times[:, k].min()),
                ratio_to_first=float(np.median(times[:, k] / times[:, 0])),
                cg=float(np.mean(np.asarray(diag.cg_iterations))),
                searches=float(np.mean(np.asarray(diag.rebuilt))),
                max_dx_l0=float(np.max(np.abs(np.asarray(final.position) - first)))
                / scene.config.l0,
                flags=int(np.bitwise_or.reduce(np.asarray(diag.flags))),
                size=args.size,
                method=args.method,
                from_time=args.from_time,
            )
        )
    write_table("variant_ab" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
