"""Ensembles against sequential runs: cost per member-step, same scene, same process.

    python -m experiments.benchmarks.ensemble_ab [--sizes 1k 5k 20k] [--members 8]
        [--steps 20] [--repeats 3] [--devices 1 2] [--groups 1 4] [--tag NAME]

A swayed tank 1 m x 0.5 m (sun preset, its Courant step) at the size's spacing; M members
with amplitudes 2..9 mm. "sequential": the solo compiled chunk (`rollout.run_chunk`) run for
each member in turn; "ensemble": `ensemble.members_chunk` (the vmapped step, shared
branches) over all M at once, its member axis over the first n devices for each n of
`--devices` (run with XLA_FLAGS=--xla_force_host_platform_device_count=2 for two host
devices), each device's members as `--groups` independent vmaps (`ensemble.member_groups`;
default: the driver's own choice for the devices). Compile excluded;
each entry is the median of `--repeats` alternated rounds of `--steps` steps. Writes
results/ensemble_ab[_TAG].{md,csv}: ms per member-step of each, their ratio (ensemble /
sequential; below 1 the ensemble pays) and the median of the rounds' own ratios
(`paired_ratio`, which the machine's drift between rounds enters less).
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

import jax
import numpy as np

import jaxmps
from experiments import REFERENCE_METHOD
from experiments.benchmarks import write_table
from jaxmps import scenes
from jaxmps.core import batching
from jaxmps.core.step import first_carry
from jaxmps.driver import ensemble
from jaxmps.driver.rollout import run_chunk

SPACING = {"1k": 1 / 44, "5k": 1 / 100, "20k": 1 / 200}  # fluid = 0.5 / l0^2: 968, 5,000, 20,000


def _timed(fn) -> float:
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - t0


def measure(
    size: str, members: int, steps: int, repeats: int, device_counts: list[int], groups: list
) -> list:
    scene = scenes.sloshing(
        length=1.0,
        depth=0.5,
        l0=SPACING[size],
        motion=jaxmps.Sway(amplitude=0.005, omega=5.3),
        method=REFERENCE_METHOD,
    )
    config = scene.config
    batch, _ = ensemble.grid(scene.params, {"motion.amplitude": 0.001 * (2 + np.arange(members))})
    solo = [ensemble.member(batch, k) for k in range(members)]
    carries = [first_carry(config, p, scene.state) for p in solo]
    t0 = time.perf_counter()
    seq = run_chunk.lower(config, solo[0], scene.state, carries[0], steps).compile()
    seq_compile = time.perf_counter() - t0

    def sequential():
        return [seq(p, scene.state, c) for p, c in zip(solo, carries, strict=True)]

    programs = {}
    for n, g in itertools.product(device_counts, groups):
        if g is None:
            g = ensemble.member_groups(jax.devices()[:n], members // n)
        sharding = ensemble.member_sharding(jax.devices()[:n]) if n > 1 else None
        states = jax.tree_util.tree_map(
            lambda a: np.broadcast_to(a, (members, *np.shape(a))), scene.state
        )
        state = ensemble.place(states, sharding)
        placed = ensemble.place(batch, sharding)
        carry = ensemble.first_carries(config, placed, state, sharding)
        t0 = time.perf_counter()
        with batching.members():
            mesh = None if sharding is None else sharding.mesh
            ens = ensemble.members_chunk.lower(config, placed, state, carry, steps, mesh, g)
            ens = ens.compile()
        programs[n, g] = (ens, (placed, state, carry), time.perf_counter() - t0)

    jax.block_until_ready(sequential())  # warm
    for ens, args, _ in programs.values():
        jax.block_until_ready(ens(*args))
    t_seq, t_ens = [], {n: [] for n in programs}
    for _ in range(repeats):  # alternated rounds
        t_seq.append(_timed(sequential))
        for n, (ens, args, _) in programs.items():
            t_ens[n].append(_timed(lambda e=ens, a=args: e(*a)))
    per = members * steps
    a = statistics.median(t_seq) / per
    rows = []
    for (n, g), (_, _, compile_s) in programs.items():
        b = statistics.median(t_ens[n, g]) / per
        rows.append(
            dict(
                size=size,
                fluid=config.n_fluid,
                members=members,
                devices=n,
                groups=g,
                steps=steps,
                sequential_ms=1e3 * a,
                ensemble_ms=1e3 * b,
                ratio=b / a,
                paired_ratio=statistics.median(
                    e / s for s, e in zip(t_seq, t_ens[n, g], strict=True)
                ),
                ratios=" / ".join(f"{e / s:.2f}" for s, e in zip(t_seq, t_ens[n, g], strict=True)),
                compile_sequential_s=seq_compile,
                compile_ensemble_s=compile_s,
            )
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", nargs="+", default=["1k", "5k", "20k"], choices=list(SPACING))
    ap.add_argument("--members", type=int, default=8)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--devices", type=int, nargs="+", default=[1])
    ap.add_argument(
        "--groups", type=int, nargs="+", default=None, help="vmaps per device (default: auto)"
    )
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    if max(args.devices) > len(jax.devices()):
        raise SystemExit(
            f"--devices {max(args.devices)}: only {len(jax.devices())} here; for host devices "
            "set XLA_FLAGS=--xla_force_host_platform_device_count=N"
        )
    rows = []
    for size in args.sizes:
        groups = args.groups or [None]
        for row in measure(size, args.members, args.steps, args.repeats, args.devices, groups):
            print(row, flush=True)
            rows.append(row)
    name = "ensemble_ab" + (f"_{args.tag}" if args.tag else "")
    write_table(name, rows)


if __name__ == "__main__":
    main()
