"""Which PPE term carries the pressure of a tank at rest: the PPE solved for each part of its
right-hand side alone, at the steps before the field flips.

    python -m experiments.validation.pressure_terms [--per-depth 40] [--steps 3000] [--threshold
        0.3]
        [--set clip_negative_pressure=false ...]

The mixed source (Sun et al.) is b = -rho/dt <div u*> + gamma rho/dt_ref^2 (n - n0)/n0, and the
Neumann walls add their constants (p_wall carries them, and the extrapolated surface's
values where the method has them); the PPE is linear in b, so p = p_div + p_density + p_wall.
The script rolls the 0.4 m x h = 0.2 m tank forward step by step (the rollout's carried
neighbour table and solver), and when the mean interior deviation from rho g (h - y) exceeds
--threshold rho g h it solves, for the eight steps before, the system with each part alone.
It prints the interior means of each part over rho g h (a healthy tank: p_wall carries the
hydrostatic field, the others are small), the number of negative pressures before the clip,
and writes experiments/validation/results/pressure_terms[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import functools
import json

import jax
import jax.numpy as jnp
import numpy as np

import jaxmps  # noqa: F401  (float64)
from experiments import LATTICE_START, REFERENCE_METHOD
from experiments.validation import write_table
from jaxmps import scenes
from jaxmps.core import pressure
from jaxmps.core import step as step_module


def capture(config, params, state, search, solver):
    """(pairs, dirichlet, divergence, n_ref, neumann, position) that `advance` hands to
    `pressure.mixed_source` and `pressure.assemble` at this step."""
    originals = pressure.mixed_source, pressure.assemble
    got = {}

    def spy_source(config_, params_, divergence, n_ref):
        got["source"] = (divergence, n_ref)
        return originals[0](config_, params_, divergence, n_ref)

    def spy_assemble(config_, params_, p, dirichlet, source, neumann=None, position=None, *rest):
        got["system"] = (p, dirichlet, neumann, position, rest)
        return originals[1](config_, params_, p, dirichlet, source, neumann, position, *rest)

    pressure.mixed_source, pressure.assemble = spy_source, spy_assemble
    try:
        step_module.advance(config, params, state, search, solver)
    finally:
        pressure.mixed_source, pressure.assemble = originals
    return got["system"], got["source"]


@functools.partial(jax.jit, static_argnums=0)
def parts(config, params, state, search, solver, interior):
    """Interior means of p_total, p_div, p_density, p_wall (over rho g h units left to the
    caller) and the count of negative unclipped pressures."""
    (p, dirichlet, neumann, position, rest), (divergence, n_ref) = capture(
        config, params, state, search, solver
    )
    zero = jnp.zeros(config.n_active, position.dtype)
    no_walls = None if neumann is None else (neumann[0], neumann[1], jnp.zeros_like(neumann[2]))
    b_div = pressure.mixed_source(config, params.replace(gamma=0.0), divergence, n_ref)
    b_density = pressure.mixed_source(config, params, jnp.zeros_like(divergence), n_ref)
    nf = config.n_fluid

    # rest: (ghost, surface values, blend); the surface values are known, as the walls are
    ghost, surface_value, blend = (*rest, None, None, None)[:3]
    no_surface = None if surface_value is None else jnp.zeros_like(surface_value)

    def solve(source, walls, values=no_surface):
        system = pressure.assemble(
            config, params, p, dirichlet, source, walls, position, ghost, values, blend
        )
        return pressure.solve(config, system, zero)[0]

    p_all = solve(b_div + b_density, neumann, surface_value)
    mean = lambda q: jnp.sum(jnp.where(interior, q[:nf], 0.0)) / jnp.sum(interior)  # noqa: E731
    return jnp.stack(
        [
            mean(p_all),
            mean(solve(b_div, no_walls)),
            mean(solve(b_density, no_walls)),
            mean(solve(zero, neumann, surface_value)),
            jnp.sum(p_all[:nf] < 0).astype(p_all.dtype),
        ]
    )


def _value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--per-depth", type=int, default=40)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--threshold", type=float, default=0.3)
    ap.add_argument("--flips", type=int, default=2, help="stop after this many flips")
    ap.add_argument("--set", nargs="*", default=[], help="scene options KEY=VALUE")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    options = {"method": REFERENCE_METHOD, **LATTICE_START}
    options |= {k: _value(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    depth = 0.2
    s = scenes.hydrostatic(width=0.4, depth=depth, l0=depth / args.per_depth, **options)
    c, params = s.config, s.params
    rho_gh = float(params.rho) * 9.81 * depth
    nf = c.n_fluid
    y0 = np.asarray(s.state.position[:nf, 1])
    interior = jnp.asarray(y0 < depth - 3 * c.l0)
    advance = jax.jit(step_module.advance, static_argnums=0)

    @jax.jit
    def deviation(state):
        ref = float(params.rho) * 9.81 * (depth - state.position[:nf, 1])
        return jnp.sum(jnp.where(interior, state.pressure[:nf] - ref, 0.0)) / jnp.sum(interior)

    state = s.state
    search = step_module._search(c, state.position, state.velocity)
    solver = step_module.first_solver(c, state)
    recent, rows, flips = [], [], 0
    for k in range(args.steps):
        recent = [*recent[-7:], (k, state, search, solver)]
        state, search, solver, _ = advance(c, params, state, search, solver)
        if k < 50 or abs(float(deviation(state))) < args.threshold * rho_gh:
            continue
        flips += 1
        for j, st, se, so in recent:
            total, div, density, wall, negative = np.asarray(parts(c, params, st, se, so, interior))
            rows.append(
                dict(
                    step=j,
                    p_total=total / rho_gh,
                    p_div=div / rho_gh,
                    p_density=density / rho_gh,
                    p_wall=wall / rho_gh,
                    negative=int(negative),
                )
            )
            print(rows[-1], flush=True)
        recent = []
        if flips >= args.flips:
            break
    if not rows:
        print(f"no step in {args.steps} deviated by more than {args.threshold} rho g h")
    tag = f"_{args.tag}" if args.tag else ""
    write_table(f"pressure_terms_h{args.per_depth}{tag}", rows or [dict(flips=0)])


if __name__ == "__main__":
    main()
