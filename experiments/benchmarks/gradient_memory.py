"""Peak memory and wall time of value+grad against the forward run, with and without
checkpointing, for dam-break rollouts of 250, 1000 and 4000 steps.

    python -m experiments.benchmarks.gradient_memory [--l0 0.0073] [--steps 250 1000 4000]

Default dam break (Martin & Moyce column, a = 0.146 m, l0 = a/20, sun preset) with a pressure
probe at the foot of the left wall; loss = mean over steps of (p / rho g 2a)^2, differentiated
with respect to (gamma, shift_coefficient, nu). Capacities are sized once from a forward pass
of the longest rollout (`jaxmps.fit_capacities`). Each case runs in its own process so that
its peak resident memory (ru_maxrss) is its own; XLA's compiled memory analysis (temporaries
+ arguments + outputs) is recorded for every case, also for those too large to run here
(run only when the analysis predicts < --max-gb). checkpoint = k nests the scan with
jax.checkpoint on chunks of k ~ sqrt(steps) steps. Time = best of --repeats executions of the
compiled function, compile time separate. Writes
experiments/benchmarks/results/gradient_memory.{md,csv}.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time

from experiments import REFERENCE_METHOD


def chunk_for(steps: int) -> int:
    k = max(1, round(math.sqrt(steps)))
    while steps % k:
        k -= 1
    return k


def child(args) -> None:
    import jax
    import jax.numpy as jnp

    import jaxmps
    from jaxmps import scenes
    from jaxmps.core.probes import PressureProbe

    caps = json.loads(args.caps)
    scene = scenes.dam_break(
        l0=args.l0, probes=[PressureProbe("p_foot", 0.0, 0.02)], method=REFERENCE_METHOD
    )
    scene.config = scene.config.replace(**caps)
    scale = float(scene.params.rho) * 9.81 * 2 * 0.146
    checkpoint = chunk_for(args.n) if args.ckpt else None

    def loss(v):
        p = scene.params.replace(**v)
        _, d = jaxmps.rollout(scene, args.n, params=p, checkpoint=checkpoint)
        return jnp.mean((d.probes[:, 0] / scale) ** 2)

    v0 = {k: scene.params.__dict__[k] for k in ("gamma", "shift_coefficient", "nu")}
    fn = jax.jit(loss) if args.mode == "forward" else jax.jit(jax.value_and_grad(loss))
    t0 = time.perf_counter()
    compiled = fn.lower(v0).compile()
    compile_s = time.perf_counter() - t0
    m = compiled.memory_analysis()
    predicted = (
        m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes
        if m is not None
        else float("nan")
    )
    row = dict(
        run=args.mode,
        steps=args.n,
        checkpoint=checkpoint or "none",
        compile_s=compile_s,
        xla_memory_gb=predicted / 1e9,
    )
    if predicted < args.max_gb * 1e9:
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(v0))
            times.append(time.perf_counter() - t0)
        row["seconds"] = min(times)
        row["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print("ROW " + json.dumps(row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--l0", type=float, default=0.146 / 20)
    ap.add_argument("--steps", type=int, nargs="+", default=[250, 1000, 4000])
    ap.add_argument("--max-gb", type=float, default=12.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--child", action="store_true")
    ap.add_argument("--n", type=int)
    ap.add_argument("--mode")
    ap.add_argument("--ckpt", type=int, default=0)
    ap.add_argument("--caps")
    args = ap.parse_args()
    if args.child:
        return child(args)

    import jaxmps
    from experiments.benchmarks import write_table
    from jaxmps import scenes
    from jaxmps.core.probes import PressureProbe

    scene = scenes.dam_break(
        l0=args.l0, probes=[PressureProbe("p_foot", 0.0, 0.02)], method=REFERENCE_METHOD
    )
    sized = jaxmps.fit_capacities(scene, max(args.steps))
    caps = dict(
        row_capacity=sized.config.capacity.row_capacity,
        max_neighbors=sized.config.capacity.max_neighbors,
    )
    print(f"{scene.config.n_fluid} fluid particles, dt = {float(scene.params.dt):.3g} s, {caps}")
    rows = []
    for n in args.steps:
        forward = None
        for mode, ckpt in (("forward", 0), ("value+grad", 0), ("value+grad", 1)):
            cmd = [sys.executable, "-m", "experiments.benchmarks.gradient_memory", "--child"]
            cmd += ["--n", str(n), "--mode", mode]
            cmd += ["--ckpt", str(ckpt), "--caps", json.dumps(caps), "--l0", str(args.l0)]
            cmd += ["--max-gb", str(args.max_gb), "--repeats", str(args.repeats)]
            out = subprocess.run(cmd, capture_output=True, text=True)
            line = [x for x in out.stdout.splitlines() if x.startswith("ROW ")]
            if not line:
                row = dict(run=mode, steps=n, checkpoint="sqrt" if ckpt else "none")
                row["error"] = (out.stderr.strip().splitlines() or ["?"])[-1][:120]
            else:
                row = json.loads(line[0][4:])
            if mode == "forward":
                forward = row.get("seconds")
            if forward and row.get("seconds"):
                row["ratio_to_forward"] = row["seconds"] / forward
            rows.append(row)
            print(row, flush=True)
    write_table("gradient_memory", rows)


if __name__ == "__main__":
    main()
