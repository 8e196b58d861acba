"""Would two host devices use the second core? The PPE's CG iteration on one CPU device against
the same iteration split over two (`shard_map`, --xla_force_host_platform_device_count=2).

    python -m experiments.benchmarks.two_devices [--size 7k] [--iterations 40] [--repeats 15]
        [--tag NAME]

XLA:CPU runs independent thunks of the step concurrently, and gets 1.25-1.43x from the second
core: pinned to one core (`bench_ratio.py --size 7k --cpus 0`, tag 7k_1core_s11) the 7k step
took 36.7 ms (sun) and 26.1 ms (classic), against 25.7 and 21.0 ms on both cores just after
(tag 7k_2cores_s11d). A data-parallel split over two host devices would give each core its
own half of the rows. This measures whether that pays for the solver's innermost loop:
the captured PPE of the sun dam break (`bench.capture_system`)
solved by `--iterations` Jacobi-PCG iterations (a fixed count, `fori_loop`), once on one
device and once with the rows split in two halves, each half gathering from the all-gathered
search direction (`lax.all_gather`) and the dot products summed over both (`lax.psum`): the
two collectives per iteration that any split of the CG loop needs. Both give the same
iterate (the largest difference is printed). Median ms per iteration, rounds alternating;
writes results/two_devices[_TAG].{md,csv}.
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
).strip()

import argparse  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from experiments.benchmarks import write_table
from experiments.benchmarks.common import capture_system, make_scene
from jaxmps.driver.rollout import run_steps  # noqa: E402


def jacobi_pcg(matvec, dot, diagonal, b, iterations: int):
    """`iterations` Jacobi-PCG iterations from zero (no stopping test: a fixed amount of work)."""

    def body(_, s):
        x, r, d, rz = s
        ad = matvec(d)
        alpha = rz / dot(d, ad)
        x, r = x + alpha * d, r - alpha * ad
        z = r / diagonal
        rz_new = dot(r, z)
        return x, r, z + rz_new / rz * d, rz_new

    z = b / diagonal
    return jax.lax.fori_loop(0, iterations, body, (jnp.zeros_like(b), b, z, dot(b, z)))[0]


def rows_matvec(index, weight, diagonal, x_all, x_rows):
    """(A x) on a block of rows: diagonal x_i - sum_k w_ik x_all[j_ik] (pressure.apply)."""
    out = diagonal * x_rows
    for k in range(index.shape[0]):
        out = out - weight[k] * x_all[index[k]]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="7k")
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    s = make_scene(args.size, "sun", preconditioner="multigrid")
    state, _ = run_steps(s.config, s.params, s.state, 20)
    system, _ = capture_system(s.config, s.params, state)
    n = system.diagonal.shape[0]
    pad = n % 2  # an even row count for two halves: a padded identity row
    index = jnp.pad(system.index, ((0, 0), (0, pad)), constant_values=n)
    weight = jnp.pad(system.weight, ((0, 0), (0, pad)))
    diagonal = jnp.pad(system.diagonal, (0, pad), constant_values=1.0)
    b = jnp.pad(system.rhs, (0, pad))
    iterations = args.iterations

    @jax.jit
    def one(index, weight, diagonal, b):
        mv = lambda v: rows_matvec(index, weight, diagonal, v, v)  # noqa: E731
        return jacobi_pcg(mv, jnp.vdot, diagonal, b, iterations)

    mesh = Mesh(np.array(jax.devices()[:2]), ("rows",))

    def half(index, weight, diagonal, b):
        def mv(v):
            return rows_matvec(
                index, weight, diagonal, jax.lax.all_gather(v, "rows", tiled=True), v
            )

        def dot(u, v):
            return jax.lax.psum(jnp.vdot(u, v), "rows")

        return jacobi_pcg(mv, dot, diagonal, b, iterations)

    two = jax.jit(
        jax.shard_map(
            half,
            mesh=mesh,
            in_specs=(P(None, "rows"), P(None, "rows"), P("rows"), P("rows")),
            out_specs=P("rows"),
        )
    )
    operands = (index, weight, diagonal, b)
    x1, x2 = one(*operands), two(*operands)
    difference = float(jnp.max(jnp.abs(x1 - x2)) / jnp.max(jnp.abs(x1)))
    times = {"one device": [], "two devices": []}
    for r in range(args.repeats):
        order = list(times) if r % 2 == 0 else list(times)[::-1]
        for name in order:
            f = one if name == "one device" else two
            t0 = time.perf_counter()
            jax.block_until_ready(f(*operands))
            times[name].append((time.perf_counter() - t0) / iterations * 1e3)
    base = np.median(times["one device"])
    rows = [
        {
            "variant": name,
            "size": args.size,
            "unknowns": n,
            "columns": int(index.shape[0]),
            "ms_per_iteration": float(np.median(t)),
            "min_ms": float(np.min(t)),
            "ratio_to_one_device": float(np.median(t) / base),
            "max_rel_difference": difference,
        }
        for name, t in times.items()
    ]
    write_table("two_devices" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
