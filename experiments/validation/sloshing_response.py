"""The response curve of a swayed tank through its first resonance, as one ensemble.

    python -m experiments.validation.sloshing_response [--l0 0.03] [--periods 1.0:2.4:15]
        [--amplitude 0.032] [--t-end 8] [--tag NAME]

Faltinsen et al.'s (2000) tank (L = 1.74 m, h = 0.6 m; T1 = 1.67 s), sway x = A sin(2 pi t/T)
from rest, A = 0.032 m, the members differing in T. For each period: the largest elevation
change over the run at the level gauge 0.05 m from the left wall, against linear theory with
its transient (`jaxmps.post.response.sway_elevation`, the same motion from rest, the same
record), and, at T = 1.3 s, against the largest elevation of Faltinsen et al.'s record over
the same time. Linear theory holds away from resonance (|T/T1 - 1| > 0.2 is reported apart);
near it the measured and simulated responses are bounded by nonlinearity and damping, the
theory is not. Writes experiments/validation/results/sloshing_response[_TAG].{md,csv,png}.
"""

from __future__ import annotations

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxmps  # noqa: E402
from experiments import REFERENCE_METHOD
from experiments.validation import RESULTS, write_table  # noqa: E402
from experiments.validation.sloshing_forced import load_csv  # noqa: E402
from jaxmps import scenes  # noqa: E402
from jaxmps.app.sweep import parse_vary  # noqa: E402
from jaxmps.driver import ensemble  # noqa: E402
from jaxmps.post import response  # noqa: E402

LENGTH, DEPTH, GAUGE = 1.74, 0.6, 0.05


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--l0", type=float, default=0.03)
    ap.add_argument("--periods", default="1.0:2.4:15", help="LO:HI:N or V1,V2,... [s]")
    ap.add_argument("--amplitude", type=float, default=0.032)
    ap.add_argument("--t-end", type=float, default=8.0)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    _, periods = parse_vary(f"motion.period={args.periods}")
    periods = np.sort(np.append(periods, 1.3)) if not np.any(np.isclose(periods, 1.3)) else periods
    scene = scenes.sloshing(
        length=LENGTH,
        depth=DEPTH,
        height=1.2,
        l0=args.l0,
        motion=jaxmps.Sway(amplitude=args.amplitude, omega=2 * np.pi / 1.3),
        probes=(jaxmps.LevelProbe(name="eta", x=GAUGE),),
        method=REFERENCE_METHOD,
    )
    batch, _ = ensemble.grid(scene.params, {"motion.omega": 2 * np.pi / periods})
    result = ensemble.ensemble(scene, batch, args.t_end, values={"motion.period": periods})
    stats = response.probe_statistics(result.probes["eta"]["time"], result.probes["eta"]["value"])
    t1 = response.natural_periods(scene.meta["tank_width"], scene.meta["depth"])[0]
    times = np.linspace(0.0, args.t_end, 4001)
    record = load_csv("faltinsen_2000_elevation_h0.6_T1.3.csv")
    window = record[record[:, 0] <= args.t_end]
    rows = []
    for k, T in enumerate(periods):
        motion = jaxmps.Sway(amplitude=args.amplitude, omega=2 * np.pi / T)
        eta = response.sway_elevation(
            GAUGE,
            times,
            lambda t, m=motion: np.asarray(m.displacement(t)),
            scene.meta["tank_width"],
            scene.meta["depth"],
            period=T,
        )
        theory = float(np.max(np.abs(eta)))
        sim = float(stats["amplitude"][k])
        rows.append(
            dict(
                period_s=float(T),
                period_over_T1=float(T / t1),
                simulated_m=sim,
                linear_theory_m=theory,
                ratio=sim / theory,
                away_from_resonance=bool(abs(T / t1 - 1) > 0.2),
                experiment_m=float(np.max(np.abs(window[:, 1])))
                if np.isclose(T, 1.3)
                else float("nan"),
                status=result.status[k],
            )
        )
        print(rows[-1], flush=True)
    away = [r["ratio"] for r in rows if r["away_from_resonance"] and r["status"] == "complete"]
    summary = dict(
        period_s="away (|T/T1 - 1| > 0.2): median ratio",
        ratio=float(np.median(away)) if away else float("nan"),
        status=f"{len(away)} periods; run {result.summary['run_time_s']:.0f} s, "
        f"{result.summary['time_per_member_step_s'] * 1e3:.2f} ms per member-step",
    )
    name = "sloshing_response" + (f"_{args.tag}" if args.tag else "")
    write_table(name, [*rows, summary])
    _plot(rows, t1, os.path.join(RESULTS, name + ".png"))


def _plot(rows: list[dict], t1: float, path: str) -> None:
    T = np.array([r["period_s"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    ax.plot(T, [r["simulated_m"] for r in rows], "o-", ms=4, label="jaxmps (ensemble)")
    ax.plot(T, [r["linear_theory_m"] for r in rows], "k--", lw=1, label="linear theory")
    exp = [(r["period_s"], r["experiment_m"]) for r in rows if np.isfinite(r["experiment_m"])]
    if exp:
        ax.plot(*zip(*exp, strict=True), "rs", label="Faltinsen et al. 2000")
    ax.axvline(t1, color="0.6", ls=":", lw=0.8)
    ax.text(t1, ax.get_ylim()[1], " T1", va="top", color="0.4")
    ax.set_yscale("log")
    ax.set_xlabel("sway period T [s]")
    ax.set_ylabel("max |eta| at the wall gauge [m]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
