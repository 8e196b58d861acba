"""jaxmps against its peers, interleaved: the ratios of issue 7 on a machine whose speed drifts.

    python -m experiments.benchmarks.bench_ratio [--size 5k] [--methods sun classic]
        [--variants default float32] [--rounds 5]
        [--steps 20] [--repeats 3] [--pysph /work/pysph-venv/bin/python] [--pysph-dx 0.03]
        [--reference-steps 3] [--cpus 0] [--tag NAME]

`bench.py` times every jaxmps row first and the peers at the end, minutes apart; on a shared
2-core machine whose speed changes by 2x within minutes (measured: the same 5k step at
43 ms and at 96 ms half an hour apart) its ratios then compare different machines.
Here each round times, back to back, a compiled 20-step jaxmps chunk per method (the same
chunk every round: one untimed, then the median of `--repeats` timed, as in `bench.py`), one
PySPH IISPH run (`peers.bench_pysph`, 200 steps, serial) and `--reference-steps` steps of the
NumPy/SciPy classic reference (`bench_reference.ClassicMPS`, median per step), and computes
the ratios within the round: fluid particle-steps/s of jaxmps over PySPH's (at its own
particle count, the per-particle rate as in `bench.py`) and over the reference's (same
particles). `--variants` adds, per method, the `bench.VARIANTS` named (float32: rows
`sun_float32_*`, ...), timed in the same rounds. Each chunk is run once untimed before it is
timed: without that, the chunk timed first after the peers had run read the 5k sun step at
33-39 ms, while alternating A/Bs of the same code within the hour gave 26-33 ms. The table has one
row per round and a summary with the median, min and max of each ratio over the rounds.

Writes experiments/benchmarks/results/bench_ratio[_TAG]_{rounds,summary}.{md,csv}.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import jax
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.common import VARIANTS, compiled_chunk, make_scene
from experiments.benchmarks.peers import DEFAULT_PYSPH, bench_pysph, reference_model


def jaxmps_chunk(size: str, method: str, steps: int, variant: str = "default"):
    """A timer for one compiled chunk of `steps` steps, started from the warm-up chunk's state
    (capacities grown as in `bench.py` if the warm-up overflows)."""
    scene = make_scene(size, method, **VARIANTS[variant])
    config, compiled, _, start, _ = compiled_chunk(
        scene.config, scene.params, scene.state, steps, f"{size} {method}"
    )

    def timed(repeats: int) -> tuple[float, float]:
        """One untimed chunk (the process may have idled through the peers' runs: its
        threads and caches wake up here), then the median of `repeats` timed chunks."""
        jax.block_until_ready(compiled(scene.params, start))
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            _, d = jax.block_until_ready(compiled(scene.params, start))
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts) / steps, float(np.mean(d.cg_iterations))

    return config.n_fluid, timed


def reference_stepper(size: str):
    c, ref = reference_model(size)

    def timed(n: int) -> float:
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            ref.step()
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)

    return c.n_fluid, timed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", default="5k")
    ap.add_argument("--methods", nargs="+", default=["sun", "classic"])
    ap.add_argument("--variants", nargs="+", default=["default"], choices=sorted(VARIANTS))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3, help="timed chunks per round (median)")
    ap.add_argument("--pysph", default=DEFAULT_PYSPH if os.path.exists(DEFAULT_PYSPH) else None)
    ap.add_argument("--pysph-dx", type=float, default=None, help="PySPH --dx (default: its own)")
    ap.add_argument("--pysph-steps", type=int, default=200)
    ap.add_argument("--reference-steps", type=int, default=3, help="0: no reference")
    ap.add_argument(
        "--cpus",
        type=int,
        nargs="+",
        help="run everything on these CPU cores only (os.sched_setaffinity, before JAX starts "
        "its threads; the PySPH subprocess inherits it): e.g. --cpus 0 for serial against serial",
    )
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    if args.cpus:
        os.sched_setaffinity(0, set(args.cpus))
    jax.config.update("jax_enable_x64", True)

    chunks = {
        m if v == "default" else f"{m}_{v}": jaxmps_chunk(args.size, m, args.steps, v)
        for v in args.variants
        for m in args.methods
    }
    reference = reference_stepper(args.size) if args.reference_steps else None
    rows = []
    for k in range(args.rounds):
        row = dict(round=k, cpus=len(os.sched_getaffinity(0)), loadavg=os.getloadavg()[0])
        for method, (n_fluid, timed) in chunks.items():
            s, cg = timed(args.repeats)
            row[f"{method}_ms"] = 1e3 * s
            row[f"{method}_cg"] = cg
            row[f"{method}_ps_per_s"] = n_fluid / s
        if args.pysph:
            p = bench_pysph(args.pysph, args.pysph_dx, args.pysph_steps)
            row["pysph_fluid"] = p["fluid"]
            row["pysph_ms"] = 1e3 * p["run_s"] / p["steps"]
            row["pysph_ps_per_s"] = p["fluid"] * p["steps"] / p["run_s"]
        if reference:
            n_fluid, timed_ref = reference
            s = timed_ref(args.reference_steps)
            row["reference_ms"] = 1e3 * s
            row["reference_ps_per_s"] = n_fluid / s
        for method in chunks:
            for peer in ("pysph", "reference"):
                if f"{peer}_ps_per_s" in row:
                    row[f"{method}_vs_{peer}"] = row[f"{method}_ps_per_s"] / row[f"{peer}_ps_per_s"]
        print(row, flush=True)
        rows.append(row)

    tag = f"_{args.tag}" if args.tag else ""
    write_table(f"bench_ratio{tag}_rounds", rows)
    summary = []
    for key in rows[0]:
        if key.endswith(("_vs_pysph", "_vs_reference", "_ms")):
            values = [r[key] for r in rows]
            summary.append(
                dict(
                    quantity=key,
                    median=statistics.median(values),
                    min=min(values),
                    max=max(values),
                    rounds=len(values),
                    size=args.size,
                )
            )
    write_table(f"bench_ratio{tag}_summary", summary)


if __name__ == "__main__":
    main()
