"""`jaxmps sweep CASE.toml --vary KEY=SPEC ...`: a case run for every combination of the
varied values as one ensemble (`driver.ensemble`), with a table and a response plot.

KEY is what the members may differ in without changing the particles or the compiled
switches: a field of the case's [motion] (amplitude, period, omega, phase, ramp) or one of
gamma, shift_coefficient, nu. SPEC is LO:HI:N (N values from LO to HI) or V1,V2,... A
quantity of the scene itself (depth, length, l0, method, a Config switch) makes another
program per value; it is refused with the loop that runs it.
"""

from __future__ import annotations

import argparse
import csv
import math
import os

import numpy as np

from jaxmps.app import casefile

MOTION_KEYS = ("amplitude", "period", "omega", "phase", "ramp")
PARAM_KEYS = ("gamma", "shift_coefficient", "nu")


def parse_vary(item: str) -> tuple[str, np.ndarray]:
    """`KEY=LO:HI:N` or `KEY=V1,V2,...` -> (key, values); refused with the form to use."""
    key, sep, spec = item.partition("=")
    key = key.strip()
    if not sep or not key or not spec:
        raise SystemExit(f"--vary expects KEY=LO:HI:N or KEY=V1,V2,..., got {item!r}")
    try:
        if ":" in spec:
            lo, hi, n = spec.split(":")
            n_values = int(n)
            if n_values < 1 or float(n) != n_values:
                raise ValueError
            values = np.linspace(float(lo), float(hi), n_values)
        else:
            values = np.array([float(v) for v in spec.split(",")])
    except ValueError:
        raise SystemExit(
            f"--vary {item!r}: give LO:HI:N (N a whole number >= 1) or V1,V2,... of numbers"
        ) from None
    if not np.all(np.isfinite(values)):
        raise SystemExit(f"--vary {item!r}: the values must be finite numbers")
    return key, values


def params_path(case: casefile.Case, key: str) -> str:
    """The Params path a sweep key sets; a key that would change the scene is refused."""
    if key.startswith("motion."):
        field = key.split(".", 1)[1]
        if case.motion is None:
            raise SystemExit(f"--vary {key}: the case has no [motion] to vary")
        if field not in MOTION_KEYS:
            raise SystemExit(
                f"--vary {key}: a [motion] sweep varies one of {', '.join(MOTION_KEYS)}"
            )
        given = "omega" if "omega" in case.motion else "period"
        if field in ("period", "omega") and field != given:
            raise SystemExit(
                f"--vary {key}: the case's [motion] gives {given}; vary motion.{given}"
            )
        return "motion.omega" if field == "period" else key
    if key in PARAM_KEYS:
        return key
    raise SystemExit(
        f"--vary {key}: the members of a sweep share one scene (its particles, its switches) "
        f"and differ in motion.{{{','.join(MOTION_KEYS)}}} or {', '.join(PARAM_KEYS)}. A sweep "
        f"over {key} needs one program per value; run them one after another, e.g.\n"
        f"  for v in 0.1 0.2 0.3; do jaxmps run CASE.toml --set {key}=$v "
        f"--out results/{key}_$v; done"
    )


def sweep_command(args: argparse.Namespace) -> int:
    """Run the sweep, write ensemble.h5, sweep.csv / sweep.md and sweep.png into --out."""
    from jaxmps.driver import ensemble
    from jaxmps.post import response

    if not args.scene.endswith(".toml"):
        raise SystemExit("jaxmps sweep takes a case file CASE.toml")
    try:
        case = casefile.load_case(args.scene, args.allow_record or ())
    except casefile.CaseError as exc:
        raise SystemExit(f"invalid case: {exc}") from None
    for key in ("method", "l0", "dt", "t_end"):
        if getattr(args, key) is not None:
            setattr(case, key, getattr(args, key))
    varied = dict(parse_vary(v) for v in args.vary)
    paths = {k: params_path(case, k) for k in varied}
    try:
        scene = casefile.build_scene(case)
    except casefile.CaseError as exc:
        raise SystemExit(f"invalid case: {exc}") from None
    if any(
        np.any(np.asarray(v) <= 0)
        for k, v in varied.items()
        if k in ("motion.period", "motion.omega")
    ):
        raise SystemExit("--vary: periods and frequencies must be > 0")
    as_params = {
        paths[k]: 2 * math.pi / v if k == "motion.period" else v for k, v in varied.items()
    }
    batch, table = ensemble.grid(scene.params, as_params)
    values = {k: table[paths[k]] for k in varied}
    if "motion.period" in values:
        values["motion.period"] = 2 * math.pi / table["motion.omega"]
    name = os.path.splitext(os.path.basename(args.scene))[0]
    out = args.out or os.path.join("results", f"sweep_{name}")
    result = ensemble.ensemble(
        scene,
        batch,
        case.run_t_end,
        save_every=args.save_every,
        out=out,
        values=values,
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    stats = {
        n: response.probe_statistics(p["time"], p["value"], args.t_from)
        for n, p in result.probes.items()
    }
    rows = _rows(values, result.status, stats)
    _write_tables(out, rows)
    periods = response.natural_periods(scene.meta["tank_width"], scene.meta["depth"])
    plot = None
    if stats:
        plot = response.response_plot(
            values,
            stats,
            os.path.join(out, "sweep.png"),
            periods=periods if scene.name == "sloshing" else None,
            status=result.status,
        )
    failed = [k for k, s in enumerate(result.status) if s != "complete"]
    if not args.quiet:
        print(
            f"{result.members} members, {len(failed)} failed; wrote {out}/ensemble.h5, "
            f"sweep.csv, sweep.md" + (", sweep.png" if plot else "")
        )
        for k in failed:
            print(f"member {k}: {result.status[k]}")
    return 1 if len(failed) == result.members else 0


def _rows(values: dict, status: list, stats: dict) -> list[dict]:
    rows = []
    for k, s in enumerate(status):
        row = {"member": k, **{key: float(v[k]) for key, v in values.items()}}
        for name, st in stats.items():
            for what in ("peak", "rms", "amplitude"):
                row[f"{name}_{what}"] = float(st[what][k])
        row["status"] = s
        rows.append(row)
    return rows


def _write_tables(out: str, rows: list[dict]) -> None:
    keys = list(rows[0])
    with open(os.path.join(out, "sweep.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.5g}" if isinstance(v, float) else str(v)  # noqa: E731
    with open(os.path.join(out, "sweep.md"), "w") as f:
        f.write("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n")
        for r in rows:
            f.write("| " + " | ".join(fmt(r[k]) for k in keys) + " |\n")


def add_parser(sub) -> argparse.ArgumentParser:
    """The `sweep` subcommand."""
    from jaxmps.core.presets import PRESETS

    s = sub.add_parser(
        "sweep",
        help="run a case for a range of motion or parameter values as one ensemble",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("scene", help="a case file CASE.toml")
    s.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=LO:HI:N",
        help="a varied key (motion.period=1.0:2.0:11, gamma=0.05,0.1); several make a grid",
    )
    s.add_argument("--method", choices=sorted(PRESETS), default=None, help="preset")
    s.add_argument("--l0", type=float, default=None, help="particle spacing [m]")
    s.add_argument("--dt", type=float, default=None, help="the members' fixed time step [s]")
    s.add_argument("--t-end", type=float, default=None, help="simulated time [s]")
    s.add_argument("--t-from", type=float, default=0.0, help="statistics from this time [s]")
    s.add_argument("--save-every", type=int, default=None, help="steps between frames")
    s.add_argument("--out", default=None, help="output directory (default results/sweep_<case>)")
    s.add_argument("--allow-record", action="append", metavar="FILE", help="as for jaxmps run")
    s.add_argument("--overwrite", action="store_true", help="replace an ensemble.h5 in --out")
    s.add_argument("--quiet", action="store_true", help="no progress")
    s.set_defaults(func=sweep_command)
    return s
