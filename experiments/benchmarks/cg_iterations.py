"""Mean CG iterations per step of the dam break for Config variants (a count, not a timing).

    python -m experiments.benchmarks.cg_iterations [--sizes 1k 5k 20k 80k] [--steps 30]
        [--variants '{}' '{"mg_overcorrection": 1.0}'] [--late-sizes 5k] [--late-time 0.25]
        [--method sun] [--tag NAME]

For every size, `--steps` steps of `bench.make_scene(size, method, preconditioner="multigrid",
**variant)` from the start (warm-started CG at the scene's tolerance, 1e-8 in float64), and for
the sizes in `--late-sizes` also from the state at `--late-time` s (run once by `simulate`
with the first variant, its grown capacities kept for every variant), where the flow has
broken up and the table is searched every step or two. The iteration counts do not depend on
the machine's speed, so variants can be compared on a shared machine without alternating.

Writes results/cg_iterations[_TAG].{md,csv}: size, phase, variant, mean and max iterations
per step, flags.
"""

from __future__ import annotations

import argparse
import json

import jax.numpy as jnp
import numpy as np

import jaxmps
from experiments.benchmarks import write_table
from experiments.benchmarks.common import make_scene
from jaxmps.core.config import CAPACITIES
from jaxmps.driver.rollout import run_steps


def late_start(size: str, method: str, variant: dict, t: float):
    """(state at time t, the capacities the run grew to) of the dam break with `variant`."""
    scene = make_scene(size, method, preconditioner="multigrid", **variant)
    r = jaxmps.simulate(scene, t, save_every=20, progress=False)
    state = scene.state.replace(
        position=jnp.asarray(r.positions[-1]),
        velocity=jnp.asarray(r.velocities[-1]),
        pressure=jnp.asarray(r.pressures[-1]),
        time=jnp.asarray(r.times[-1], scene.state.time.dtype),
    )
    return state, {name: r.config[name] for name in CAPACITIES if r.config.get(name)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", nargs="+", default=["1k", "5k", "20k", "80k"])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--variants", nargs="+", default=["{}", '{"mg_overcorrection": 1.0}'])
    ap.add_argument("--late-sizes", nargs="*", default=["5k"])
    ap.add_argument("--late-time", type=float, default=0.25)
    ap.add_argument("--method", default="sun")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    variants = [json.loads(v) for v in args.variants]
    rows = []
    for size in args.sizes:
        starts = {"start": (None, {})}
        if size in args.late_sizes:
            starts[f"t = {args.late_time} s"] = late_start(
                size, args.method, variants[0], args.late_time
            )
        for variant in variants:
            scene = make_scene(size, args.method, preconditioner="multigrid", **variant)
            for phase, (state, capacities) in starts.items():
                config = scene.config.replace(**capacities)
                _, diag = run_steps(config, scene.params, state or scene.state, args.steps)
                iterations = np.asarray(diag.cg_iterations)
                rows.append(
                    dict(
                        size=size,
                        fluid=config.n_fluid,
                        phase=phase,
                        variant=json.dumps(variant),
                        steps=args.steps,
                        cg_mean=float(iterations.mean()),
                        cg_max=int(iterations.max()),
                        flags=int(np.bitwise_or.reduce(np.asarray(diag.flags))),
                    )
                )
                print(rows[-1], flush=True)
    write_table("cg_iterations" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
