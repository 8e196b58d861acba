"""The growing modes of a tank at rest: eigenvalues of one step's Jacobian.

    python -m experiments.validation.stability_modes [--per-depth 15] [--settle 0 1500] [--set
        KEY=VALUE]

The step maps the fluid's (x, u) to (x', u'); its Jacobian at a state of the 0.3 m x 0.15 m
tank (l0 = depth / per-depth) is taken by forward mode and its eigenvalues computed. An
eigenvalue above 1 is a mode that grows every step, one below -1 a mode that flips sign and
grows (a period-2 oscillation). For the two extreme ones the script says where the mode lives
(the largest velocity amplitude by depth below the top particle, in l0), how much it changes
the number density (`density_change`: RMS of dn/n0 per l0 of the largest displacement), and
what drives it: the velocity increment of one step along the mode's displacement dx,
(du' . dx)/(dt |dx|^2) [1/s^2], split into the part from the gradient's dependence on the
positions at the step's pressure (`geometric`) and the part from the change of the pressure
(`pressure_change`); a growing mode has a positive sum, ~ (ln lambda / dt)^2. --settle: steps
rolled before the Jacobian is taken (0: the initial lattice). Writes
experiments/validation/results/stability_modes[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

import jaxmps  # noqa: F401  (float64)
from experiments import LATTICE_START, REFERENCE_METHOD
from experiments.validation import scene_options, write_table
from jaxmps import scenes
from jaxmps.core import operators
from jaxmps.core import step as step_module
from jaxmps.driver.rollout import run_steps

BANDS = ((0, 1.5), (1.5, 3.5), (3.5, 6.5), (6.5, 1e9))


def jacobian(config, params, state) -> np.ndarray:
    """d(x', u', p')/d(x, u, p) over the fluid's positions and velocities and every
    particle's pressure (a step reads the last pressure: the CG start, the corrected
    Laplacian's gradient)."""
    nf, n = config.n_fluid, state.pressure.shape[0]

    def f(z):
        x, u = z[: 2 * nf].reshape(nf, 2), z[2 * nf : 4 * nf].reshape(nf, 2)
        moved = state.replace(
            position=state.position.at[:nf].set(x),
            velocity=state.velocity.at[:nf].set(u),
            pressure=z[4 * nf :],
        )
        new, _ = step_module.step(config, params, moved)
        return jnp.concatenate([new.position[:nf].ravel(), new.velocity[:nf].ravel(), new.pressure])

    z = jnp.concatenate([state.position[:nf].ravel(), state.velocity[:nf].ravel(), state.pressure])
    assert z.shape[0] == 4 * nf + n
    return np.asarray(jax.jit(jax.jacfwd(f))(z))


def anatomy(config, params, state, vector) -> dict:
    """density_change, geometric and pressure_change of the mode `vector` (see above)."""
    nf, dt = config.n_fluid, params.dt
    v = np.real(vector)
    dx = jnp.asarray(v[: 2 * nf].reshape(nf, 2))
    du = jnp.asarray(v[2 * nf : 4 * nf].reshape(nf, 2))
    dp = jnp.asarray(v[4 * nf :])

    def run(x, u, p):
        moved = state.replace(
            position=state.position.at[:nf].set(x),
            velocity=state.velocity.at[:nf].set(u),
            pressure=p,
        )
        new, _ = step_module.step(config, params, moved)
        return new.pressure, new.velocity[:nf]

    z = (state.position[:nf], state.velocity[:nf], state.pressure)
    (p_new, _), (dp_new, du_new) = jax.jvp(run, z, (dx, du, dp))
    # the predictor x* = x + dt (u + dt f): at rest f = g, the same for every particle
    x_star = state.position.at[:nf].add(dt * (state.velocity[:nf] + dt * params.gravity))
    table = step_module._search(config, x_star).table

    def gradient(x, p):
        pairs = operators.pairs(config, x_star.at[:nf].set(x), table, near=True)
        return operators.pressure_gradient(config, pairs, p)[:nf]

    _, geometric = jax.jvp(lambda x: gradient(x, p_new), (x_star[:nf],), (dx + dt * du,))
    _, pressure = jax.jvp(lambda p: gradient(x_star[:nf], p), (p_new,), (dp_new,))

    def along(a):
        return float(jnp.vdot(a, dx) / jnp.vdot(dx, dx) / dt)

    def density(x):
        pairs = operators.pairs(config, state.position.at[:nf].set(x), table, near=True)
        return operators.number_density(pairs)[:nf] / config.n0

    _, dn = jax.jvp(density, (state.position[:nf],), (dx,))
    return dict(
        density_change=float(jnp.sqrt(jnp.mean(dn**2)) * config.l0 / jnp.max(jnp.abs(dx))),
        increment=along(du_new - du),
        geometric=along(-dt / params.rho * geometric),
        pressure_change=along(-dt / params.rho * pressure),
    )


def where(vector: np.ndarray, depth: np.ndarray) -> str:
    nf = len(depth)
    amplitude = np.linalg.norm(np.abs(vector[2 * nf : 4 * nf]).reshape(nf, 2), axis=1)
    amplitude /= amplitude.max()
    return " / ".join(f"{amplitude[(depth >= a) & (depth < b)].max():.2f}" for a, b in BANDS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--per-depth", type=int, default=15)
    ap.add_argument("--settle", type=int, nargs="+", default=[0, 1500])
    ap.add_argument("--set", nargs="*", default=[], help="scene options KEY=VALUE (JSON values)")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    options = {"method": REFERENCE_METHOD, **LATTICE_START, **scene_options(args.set)}
    depth = 0.15
    s = scenes.hydrostatic(width=0.3, depth=depth, l0=depth / args.per_depth, **options)
    c, params = s.config, s.params
    rows = []
    for settle in args.settle:
        state = s.state
        if settle:
            state, _ = run_steps(c, params, s.state, settle)
        values, vectors = np.linalg.eig(jacobian(c, params, state))
        y = np.asarray(state.position[: c.n_fluid, 1])
        depth_l0 = (y.max() - y) / c.l0
        for name, k in (
            ("most negative", np.argmin(values.real)),
            ("largest", np.argmax(values.real)),
        ):
            rows.append(
                dict(
                    settle_steps=settle,
                    mode=name,
                    eigenvalue=float(values[k].real),
                    imaginary=float(values[k].imag),
                    growing_modes=int((np.abs(values) > 1 + 1e-9).sum()),
                    velocity_by_depth=where(vectors[:, k], depth_l0),
                    **anatomy(c, params, state, vectors[:, k]),
                )
            )
            print(rows[-1], flush=True)
    write_table("stability_modes" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
