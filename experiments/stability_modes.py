"""The growing modes of a tank at rest: eigenvalues of one step's Jacobian.

    python experiments/stability_modes.py [--per-depth 15] [--settle 0 1500] [--set KEY=VALUE]

The step maps the fluid's (x, u) to (x', u'); its Jacobian at a state of the 0.3 m x 0.15 m
tank (l0 = depth / per-depth) is taken by forward mode and its eigenvalues computed. An
eigenvalue above 1 is a mode that grows every step, one below -1 a mode that flips sign and
grows (a period-2 oscillation). For the two extreme ones the script says where the mode lives
(the largest velocity amplitude by depth below the top particle, in l0). --settle: steps
rolled before the Jacobian is taken (0: the initial lattice). Writes
experiments/results/stability_modes[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
from _table import write_table

import jaxmps  # noqa: F401  (float64)
from jaxmps import scenes
from jaxmps.rollout import run_steps

step_module = sys.modules["jaxmps.step"]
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
    options = {k: json.loads(v) for k, v in (kv.split("=", 1) for kv in args.set)}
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
                )
            )
            print(rows[-1], flush=True)
    write_table("stability_modes" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
