"""What one step's PPE solve can leave for the next: a start for CG, and its preconditioner.

    python -m experiments.benchmarks.ppe_memory [--size 5k] [--method classic] [--start 20]
        [--steps 11] [--tag NAME]

Runs the benchmark's dam break (`bench.make_scene`, multigrid) for `--start` steps, then
captures the PPE of each of the next `--steps` steps (`bench.capture_system`, the step's own
system) and solves it to the step's tolerance. Two tables:

- starts: CG iterations and ||b - A p_0|| / ||b|| of each step's solve from p_0 = 0, from the
  state's pressure (clipped at 0), from the last unclipped solution p^n, from
  2 p^n - p^(n-1) (the rollout's start, `step._start`),
  from 3 p^n - 3 p^(n-1) + p^(n-2), and from the energy-optimal combination of the last two
  (the Galerkin projection onto span{p^n, p^(n-1)}: two more matvecs);
- reuse: CG iterations of each step's solve (from the state's pressure) with the multigrid
  preconditioner of the step `lag` steps earlier: "all" (its hierarchy with its own matvec
  and diagonal, what `Config.mg_reuse` carries), "masked" (the same as S M S + J: M only on
  the rows free in both systems, Jacobi on the rows free now and not then) and "grid" (only
  its grid levels; the rows of A P and the cells from the current system); and how many
  Dirichlet (free-surface) rows differ between the two systems.

Writes results/ppe_memory_{starts,reuse}_<size>_<method>_t<start>[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import functools

import jax
import jax.numpy as jnp
import numpy as np

from experiments.benchmarks import write_table
from experiments.benchmarks.common import capture_system, make_scene
from jaxmps.core import multigrid, pressure
from jaxmps.driver.rollout import run_steps


@functools.partial(jax.jit, static_argnums=(0, 4))
def solve_with(config, system, earlier, x0, mode):
    """PCG on `system` from x0 with the V-cycle of `earlier` (mode "all" or "grid")."""
    h = multigrid.build(config, earlier)
    smoother = earlier
    if mode == "grid":
        fresh = multigrid.build(config, system)
        h = fresh._replace(stencils=h.stencils, coarsest_inverse=h.coarsest_inverse)
        smoother = system
    matvec = functools.partial(pressure.apply, smoother)

    def precondition(r):
        return multigrid.precondition(config, h, matvec, smoother.diagonal, r)

    if mode == "masked":  # S M S + J: M on the rows free in both, Jacobi on the newly free
        both = ~system.dirichlet & ~earlier.dirichlet
        new = ~system.dirichlet & earlier.dirichlet
        inner = precondition

        def precondition(r):
            return jnp.where(both, inner(jnp.where(both, r, 0.0)), 0.0) + jnp.where(
                new, r / system.diagonal, jnp.where(system.dirichlet, r, 0.0)
            )

    x0 = jnp.where(system.dirichlet, 0.0, x0)
    return pressure.pcg(
        functools.partial(pressure.apply, system),
        system.rhs,
        x0,
        precondition,
        config.tolerance,
        config.ppe.cg_maxiter,
    )


def projected(system, basis):
    """argmin over x in span(basis) of ||x - A^-1 b||_A: x = V c, (V^T A V) c = V^T b."""
    v = [jnp.where(system.dirichlet, 0.0, b) for b in basis]
    av = [pressure.apply(system, b) for b in v]
    gram = jnp.array([[jnp.vdot(a, w) for w in av] for a in v])
    rhs = jnp.array([jnp.vdot(a, system.rhs) for a in v])
    c = jnp.linalg.lstsq(gram, rhs)[0]
    return sum(ci * b for ci, b in zip(c, v, strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="5k")
    ap.add_argument("--method", default="classic")
    ap.add_argument("--start", type=int, default=20)
    ap.add_argument("--steps", type=int, default=11)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    s = make_scene(args.size, args.method, preconditioner="multigrid")
    config, params = s.config, s.params
    state, _ = run_steps(config, params, s.state, args.start)
    t0 = float(state.time)
    systems, solutions = [], []
    for _ in range(args.steps):
        system, x0 = capture_system(config, params, state)
        p, _ = solve_with(config, system, system, x0, "all")
        systems.append((system, x0))
        solutions.append(p)
        state, _ = run_steps(config, params, state, 1)

    rows = []
    for k, (system, x0) in enumerate(systems):
        h = solutions[:k]
        starts = {"zero": jnp.zeros_like(x0), "state (clipped)": x0}
        if k >= 1:
            starts["p^n"] = h[-1]
        if k >= 2:
            starts["2p^n - p^(n-1)"] = 2 * h[-1] - h[-2]
            starts["projection on p^n, p^(n-1)"] = projected(system, h[-2:])
        if k >= 3:
            starts["3p^n - 3p^(n-1) + p^(n-2)"] = 3 * h[-1] - 3 * h[-2] + h[-3]
        b = jnp.linalg.norm(system.rhs)
        for name, start in starts.items():
            _, info = solve_with(config, system, system, start, "all")
            r0 = system.rhs - pressure.apply(system, jnp.where(system.dirichlet, 0.0, start))
            rows.append(
                dict(
                    step=args.start + k + 1,
                    start=name,
                    cg_iterations=int(info.iterations),
                    r0_rel=float(jnp.linalg.norm(r0) / b),
                )
            )
    suffix = f"{args.size}_{args.method}_t{args.start}" + (f"_{args.tag}" if args.tag else "")
    print(f"t = {t0:.4f} s after {args.start} steps")
    print(write_table(f"ppe_memory_starts_{suffix}", rows))

    surface = [np.asarray(system.dirichlet) for system, _ in systems]
    rows = []
    for lag in (0, 1, 2, 5, 10):
        if lag >= len(systems):
            continue
        for mode in ("all", "masked", "grid"):
            its = [
                int(
                    solve_with(config, systems[k][0], systems[k - lag][0], systems[k][1], mode)[
                        1
                    ].iterations
                )
                for k in range(lag, len(systems))
            ]
            rows.append(
                dict(
                    lag=lag,
                    reused=mode,
                    mean_cg=float(np.mean(its)),
                    max_cg=max(its),
                    iterations=" ".join(map(str, its)),
                    # Dirichlet rows that differ from those of the preconditioner's system
                    surface_changed=" ".join(
                        str(int(np.sum(surface[k] != surface[k - lag])))
                        for k in range(lag, len(systems))
                    ),
                )
            )
    print(write_table(f"ppe_memory_reuse_{suffix}", rows))


if __name__ == "__main__":
    main()
