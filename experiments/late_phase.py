"""The step late in a flow, where the start-phase benchmark does not look.

    python experiments/late_phase.py [--size 7k] [--method sun] [--t-end 0.25]
        [--config '{"search_lead": 0.0}'] [--tag NAME]

Runs the benchmark's dam break (`bench.make_scene`) with the host driver to t_end (capacities
grown as a user's run grows them), then reports: per 0.05 s window, the neighbour searches per
step and the CG iterations; the search alone (`neighbors.build`, median of 15) at the scene's
capacities and at the run's; and a 20-step chunk from the final state (median of 5) against
the same chunk from the state after 20 steps. Writes
results/late_phase_<size>_<method>[_TAG]{,_windows}.{md,csv}.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np
from _table import write_table
from bench import developed, make_scene

from jaxmps import neighbors
from jaxmps.rollout import run_steps


def median_time(f, *args, repeats: int) -> float:
    jax.block_until_ready(f(*args))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="7k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--t-end", type=float, default=0.25)
    ap.add_argument("--config", default="{}", help="JSON dict of Config fields to override")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    scene = make_scene(args.size, args.method, **json.loads(args.config))
    t0 = time.perf_counter()
    grown_scene, result = developed(scene, args.t_end)
    wall = time.perf_counter() - t0
    d = result.diagnostics
    times, searches, cg = (np.asarray(d[k]) for k in ("time", "rebuilt", "cg_iterations"))
    windows = []
    edges = np.arange(0.0, args.t_end + 1e-9, 0.05)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (times > lo) & (times <= hi)
        rate, iterations = float(searches[m].mean()), float(cg[m].mean())
        windows.append(
            dict(t_from=lo, t_to=hi, steps=int(m.sum()), searches_per_step=rate, cg=iterations)
        )
    grown, late = grown_scene.config, grown_scene.state
    early, _ = run_steps(grown, scene.params, scene.state, 20)
    row = dict(
        size=args.size,
        method=args.method,
        config=args.config,
        t_end=float(result.times[-1]),
        run_s=wall,
        regrows=result.summary["regrows"],
        **{f"scene_{k}": getattr(scene.config, k) for k in ("row_capacity",)},
        **{f"run_{k}": result.summary[k] for k in ("row_capacity",)},
    )
    for name, config in (("scene", scene.config), ("run", grown)):
        search = jax.jit(lambda x, c=config: neighbors.build(c, x))
        row[f"search_ms_{name}_caps"] = 1e3 * median_time(search, late.position, repeats=15)
    chunk = run_steps.lower(grown, scene.params, late, 20).compile()
    for name, state in (("early", early), ("late", late)):
        _, diag = chunk(scene.params, state)
        row[f"step_ms_{name}"] = 1e3 * median_time(chunk, scene.params, state, repeats=5) / 20
        row[f"searches_per_step_{name}"] = float(np.mean(np.asarray(diag.rebuilt)))
        row[f"cg_{name}"] = float(np.mean(np.asarray(diag.cg_iterations)))
    name = f"late_phase_{args.size}_{args.method}" + (f"_{args.tag}" if args.tag else "")
    write_table(name + "_windows", windows)
    write_table(name, [row])


if __name__ == "__main__":
    main()
