"""Where one PPE solve's time goes, piece by piece, on the step's own captured system.

    python -m experiments.benchmarks.solve_anatomy [--size 7k] [--method sun] [--rounds 5] [--tag
        NAME]

Runs the benchmark's dam break (`bench.make_scene`, multigrid) for 20 steps, captures the PPE
the next step hands to `pressure.solve` (`solve_ab.captured_system`) and times, each compiled
once and as the median of `--rounds` rounds of repeated calls:

- solve: `pressure.solve` as the step runs it (warm start, tolerance, the V-cycle), and its
  CG iterations; ms_per_iter = solve / iterations (the build included);
- build: `multigrid.build` alone (once per solve; the pieces below take its hierarchy);
- per CG iteration, each as N = 20 applications in a `fori_loop` (ms per application):
  matvec (`pressure.apply`), preconditioner (`multigrid.precondition`, one V-cycle with its
  own matvec), grid_vcycle (the grid levels only), restriction (the segment sum onto the
  first coarse level), a_p_e (the 9 gathers of A P e), and the CG skeleton (`pressure.pcg`
  with the diagonal as matvec and a scaling as preconditioner: the loop, the updates and
  the dot products without any gather);
- jacobi_pcg and mg_pcg: `pressure.pcg` for exactly N iterations (tolerance 0) with Jacobi
  and with the V-cycle, ms per iteration.

The pieces add up to less than the solve: what is left (`glue`) is what the thunks of one
CG iteration cost together beyond the same work done alone (their dispatch, the hand-offs
between the two cores). Writes results/solve_anatomy_<size>_<method>[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.solve_ab import captured_system
from jaxmps.core import fusion, multigrid, pressure

N = 20  # applications per timed loop, CG iterations of the fixed-length solves


def median_ms(fn, *args, rounds: int, repeats: int = 5) -> float:
    """Median over rounds of the mean time of `repeats` calls, in ms (one untimed call first)."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(repeats):
            jax.block_until_ready(fn(*args))
        times.append((time.perf_counter() - t0) / repeats)
    return 1e3 * float(np.median(times))


def pieces(config, system):
    """The jitted pieces of one solve: name -> (function of (system, vector), per-call divisor)."""
    ny, nx = multigrid.grid_shapes(config)[0]

    def loop(body):
        return jax.jit(
            lambda s, h, x: jax.lax.fori_loop(0, N, lambda i, v: body(s, h, v) * 1e-3, x)
        )

    def matvec(s, h, x):
        return pressure.apply(s, x)

    def precondition(s, h, r):
        mv = functools.partial(pressure.apply, s)
        return multigrid.precondition(config, h, mv, s.diagonal, r)

    def grid(s, h, r):
        # the first coarse level's residual: r restricted onto the cells (any size of grid)
        rc = jax.ops.segment_sum(r, h.cell, num_segments=ny * nx + 1, mode=fusion.IN_BOUNDS)
        g = rc[:-1].reshape(ny, nx)
        return jax.lax.fori_loop(
            0, N, lambda i, v: multigrid._grid_vcycle(config, h, 0, v) * 1e-3, g
        )

    def restriction(s, h, r):
        m = ny * nx + 1

        def body(i, v):
            rc = jax.ops.segment_sum(v, h.cell, num_segments=m, mode=fusion.IN_BOUNDS)
            return v * 1e-3 + fusion.take(rc, h.cell)

        return jax.lax.fori_loop(0, N, body, r)

    def a_p_e(s, h, r):
        size = (ny + 2) * (nx + 2)

        def body(i, v):
            padded = jnp.pad(v[:size], (0, max(0, size - v.shape[0])))
            out = jnp.zeros_like(v)
            for o in range(multigrid.STENCIL**2):
                out = out + h.coupling[o] * fusion.take(padded, h.neighbor_cell[o])
            return out * 1e-3

        return jax.lax.fori_loop(0, N, body, r)

    def skeleton(s, h, b):
        return pressure.pcg(
            lambda x: s.diagonal * x, b, jnp.zeros_like(b), lambda r: 0.5 * r, 0.0, N
        )[0]

    def jacobi_pcg(s, h, b):
        mv = functools.partial(pressure.apply, s)
        return pressure.pcg(mv, b, jnp.zeros_like(b), lambda r: r / s.diagonal, 0.0, N)[0]

    def mg_pcg(s, h, b):
        mv = functools.partial(pressure.apply, s)

        def m(r):
            return multigrid.precondition(config, h, mv, s.diagonal, r)

        return pressure.pcg(mv, b, jnp.zeros_like(b), m, 0.0, N)[0]

    return {
        "matvec": (loop(matvec), N),
        "preconditioner": (loop(precondition), N),
        "grid_vcycle": (jax.jit(grid), N),
        "restriction": (jax.jit(restriction), N),
        "a_p_e": (jax.jit(a_p_e), N),
        "cg_skeleton": (jax.jit(skeleton), N),
        "jacobi_pcg": (jax.jit(jacobi_pcg), N),
        "mg_pcg": (jax.jit(mg_pcg), N),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", default="7k")
    ap.add_argument("--method", default="sun")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    config, system, x0 = captured_system(args.size, args.method)
    solve = jax.jit(lambda s, x: pressure.solve(config, s, x))
    _, info = solve(system, x0)
    iterations = int(info.iterations)
    build = jax.jit(lambda s: multigrid.build(config, s))
    hierarchy = build(system)

    solve_ms = median_ms(lambda s, x: solve(s, x)[0], system, x0, rounds=args.rounds)
    build_ms = median_ms(build, system, rounds=args.rounds)
    timed = {
        name: median_ms(fn, system, hierarchy, system.rhs, rounds=args.rounds) / per
        for name, (fn, per) in pieces(config, system).items()
    }
    # one solve of the captured system, priced from the pieces alone
    per_iter = (
        2 * timed["matvec"] + (timed["preconditioner"] - timed["matvec"]) + timed["cg_skeleton"]
    )
    rows = [
        dict(piece="solve", ms=solve_ms, per="solve", note=f"{iterations} CG iterations"),
        dict(piece="solve / iterations", ms=solve_ms / iterations, per="iteration"),
        dict(piece="build", ms=build_ms, per="solve"),
    ]
    rows += [dict(piece=name, ms=ms, per="application or iteration") for name, ms in timed.items()]
    rows.append(
        dict(
            piece="glue",
            ms=(solve_ms - build_ms) / iterations - per_iter,
            per="iteration",
            note="(solve - build) / iterations - (2 matvec + preconditioner beyond its "
            "matvec + skeleton)",
        )
    )
    for r in rows:
        r.update(size=args.size, method=args.method, unknowns=config.n_active)
    tag = f"_{args.tag}" if args.tag else ""
    write_table(f"solve_anatomy_{args.size}_{args.method}{tag}", rows)


if __name__ == "__main__":
    main()
