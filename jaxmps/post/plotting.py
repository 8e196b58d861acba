"""Matplotlib figures: particle snapshots coloured by pressure, front position against data."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxmps.core.config import DUMMY  # noqa: E402


def snapshots(result, path: str, n: int = 4) -> str:
    """`n` frames side by side, fluid and wall particles coloured by pressure [Pa]."""
    frames = np.unique(np.linspace(0, len(result.times) - 1, n).round().astype(int))
    solid = result.kinds != DUMMY
    pmax = float(np.percentile(result.pressures[:, solid], 99.5)) or 1.0
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 3.4), squeeze=False)
    l0 = result.config["l0"]
    l0 = result.config["l0"]
    lo = result.positions[0].min(axis=0)
    hi = result.positions[0].max(axis=0)
    fig.canvas.draw()
    width_pts = axes[0, 0].get_window_extent().width * 72 / fig.dpi
    size = (0.9 * l0 / max(hi - lo) * width_pts) ** 2  # marker area in pt^2: one particle
    for ax, f in zip(axes[0], frames, strict=True):
        x = result.positions[f]
        ax.scatter(*x[~solid].T, s=size, c="0.8", marker="s", linewidths=0)
        sc = ax.scatter(
            *x[solid].T,
            s=size,
            c=result.pressures[f, solid],
            cmap="viridis",
            vmin=0,
            vmax=pmax,
            linewidths=0,
        )
        ax.set_title(f"t = {result.times[f]:.3f} s")
        span = hi - lo
        ax.set_xlim(lo[0] - 0.02 * span[0], hi[0] + 0.02 * span[0])
        ax.set_ylim(lo[1] - 0.02 * span[1], hi[1] + 0.1 * span[1])
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(sc, ax=axes[0].tolist(), label="pressure [Pa]", shrink=0.8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def front_plot(runs: list[tuple[str, dict]], data: np.ndarray, path: str) -> str:
    """Z(T) of one or more runs (label, dam_break_errors output) against Martin & Moyce."""
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(data[:, 0], data[:, 1], "ko", ms=4, label="Martin & Moyce (1952)")
    for label, err in runs:
        ax.plot(err["T"], err["Z"], "-", label=f"{label} (RMS {err['rms_raw']:.3f})")
        if not math.isclose(err["shift"], 0.0):
            ax.plot(
                np.asarray(err["T"]) + err["shift"],
                err["Z"],
                "--",
                lw=0.8,
                label=f"{label} shifted dT={err['shift']:+.2f} (RMS {err['rms_shifted']:.3f})",
            )
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = front / a")
    ax.set_xlim(0, 3.5)
    ax.set_ylim(1, 4.2)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def probe_plot(result, path: str, reference: dict | None = None) -> str:
    """Probe histories (pressure gauges in one panel, level gauges in another), with optional
    reference data {probe name: (time, value, label)} on the same axes."""
    from jaxmps.core.probes import PressureProbe

    probes = result.config.get("probes", [])
    kinds = {p["name"]: p["type"] for p in probes}
    groups = [
        ("pressure [Pa]", [n for n in result.probes if kinds.get(n) == PressureProbe.__name__]),
        ("water level [m]", [n for n in result.probes if kinds.get(n) != PressureProbe.__name__]),
    ]
    groups = [g for g in groups if g[1]]
    fig, axes = plt.subplots(len(groups), 1, figsize=(7, 2.8 * len(groups)), squeeze=False)
    for ax, (label, names) in zip(axes[:, 0], groups, strict=True):
        for name in names:
            series = result.probes[name]
            (line,) = ax.plot(series["time"], series["value"], lw=0.9, label=name)
            if reference and name in reference:
                t, v, ref_label = reference[name]
                ax.plot(t, v, ".", ms=2.5, color=line.get_color(), label=ref_label)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def diagnostics_plot(result, path: str) -> str:
    """Per-step diagnostics against time: u_max, Courant number, CG iterations."""
    d = result.diagnostics
    panels = [
        ("u_max", "u_max [m/s]"),
        ("courant", "Courant number"),
        ("cg_iterations", "CG iterations"),
    ]
    panels = [(k, label) for k, label in panels if k in d and len(d[k])]
    fig, axes = plt.subplots(max(1, len(panels)), 1, figsize=(7, 1.9 * max(1, len(panels))))
    axes = np.atleast_1d(axes)
    for ax, (key, label) in zip(axes, panels, strict=False):
        ax.plot(d["time"], d[key], lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def summary_figures(result, out: str, reference: dict | None = None) -> dict[str, str]:
    """The figures of a run in directory `out`: snapshots, diagnostics, probe histories (with
    `reference` records overlaid, see probe_plot); a scene's own figures come from
    `scenes.figures`. Returns {figure name: path}."""
    import os

    os.makedirs(out, exist_ok=True)
    files = {"snapshots": snapshots(result, os.path.join(out, "snapshots.png"))}
    if result.diagnostics:
        files["diagnostics"] = diagnostics_plot(result, os.path.join(out, "diagnostics.png"))
    if result.probes:
        files["probes"] = probe_plot(result, os.path.join(out, "probes.png"), reference)
    return files


def calibration_plot(
    history: list[dict],
    curves: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]],
    path: str,
) -> str:
    """Loss and fitted parameters per iteration (top), and for every probe the measured
    record with the simulated history before and after calibration (one panel each).
    curves: probe -> {"data" | "before" | "after": (t, value)}."""
    fitted = [k for k in history[0] if k not in ("iteration", "loss", "grad_norm", "seconds")]
    n = len(curves)
    fig, axes = plt.subplots(1 + n, 1, figsize=(7, 2.4 * (1 + n)), squeeze=False)
    ax = axes[0, 0]
    it = [h["iteration"] for h in history]
    ax.semilogy(it, [h["loss"] for h in history], "k.-", label="loss")
    ax.set(xlabel="iteration", ylabel="loss")
    twin = ax.twinx()
    for k in fitted:
        v = np.asarray([h[k] for h in history])
        twin.plot(it, v / (abs(v[0]) or 1.0), lw=0.8, label=f"{k} / start")
    twin.legend(fontsize=7, loc="upper right")
    for ax, (name, c) in zip(axes[1:, 0], curves.items(), strict=True):
        if "data" in c:
            ax.plot(*c["data"], "k.", ms=2, label="measured")
        for key, style in (("before", ":"), ("after", "-")):
            if key in c:
                ax.plot(*c[key], style, lw=0.9, label=f"jaxmps {key}")
        ax.set(xlabel="t [s]", ylabel=name)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
