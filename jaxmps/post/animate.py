"""Animations of a run: particles coloured by pressure, probes marked, a time stamp.

MP4 through ffmpeg when it is on PATH, otherwise an animated GIF through Pillow (which comes
with matplotlib).
"""

from __future__ import annotations

import os
import shutil

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from jaxmps.core.config import DUMMY  # noqa: E402


def default_format() -> str:
    """ "mp4" when ffmpeg is on PATH, else "gif"."""
    return "mp4" if shutil.which("ffmpeg") else "gif"


def animate(
    result,
    path: str | os.PathLike | None = None,
    *,
    fps: int = 10,
    stride: int = 1,
    dpi: int = 100,
) -> str:
    """Write an animation of `result` (a jaxmps.Result, e.g. from io.load) and return its path.

    path: .mp4 (needs ffmpeg) or .gif; default next to the result file (result.mp4 when
    ffmpeg is on PATH, else result.gif). stride: use every stride-th frame. Pressure gauges
    are drawn as red circles, level gauges as dashed vertical lines.
    """
    if path is None:
        base = os.path.splitext(result.path)[0] if result.path else "animation"
        path = f"{base}.{default_format()}"
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".mp4":
        if not shutil.which("ffmpeg"):
            raise ValueError(
                f"{path}: writing MP4 needs ffmpeg on PATH; install it or write a .gif instead"
            )
        writer = animation.FFMpegWriter(fps=fps)
    elif ext == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        raise ValueError(f"{path}: the animation must be a .mp4 or .gif file, not {ext or '?'}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")

    frames = range(0, len(result.times), stride)
    solid = result.kinds != DUMMY
    pmax = float(np.percentile(result.pressures[:, solid], 99.5)) or 1.0
    l0 = result.config["l0"]
    lo = result.positions[0].min(axis=0)
    hi = result.positions[0].max(axis=0)
    span = hi - lo
    aspect = (1.12 * span[1]) / (1.04 * span[0])
    fig, ax = plt.subplots(figsize=(6.4, min(8.0, max(3.0, 5.2 * aspect + 0.8))))
    ax.set_xlim(lo[0] - 0.02 * span[0], hi[0] + 0.02 * span[0])
    ax.set_ylim(lo[1] - 0.02 * span[1], hi[1] + 0.1 * span[1])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.canvas.draw()
    width_pts = ax.get_window_extent().width * 72 / fig.dpi
    size = (0.9 * l0 / max(span) * width_pts) ** 2
    x0 = result.positions[0]
    ax.scatter(*x0[~solid].T, s=size, c="0.8", marker="s", linewidths=0)
    sc = ax.scatter(
        *x0[solid].T,
        s=size,
        c=result.pressures[0, solid],
        cmap="viridis",
        vmin=0,
        vmax=pmax,
        linewidths=0,
    )
    for p in result.config.get("probes", []):
        if p["type"] == "PressureProbe":
            ax.plot(p["x"], p["y"], "o", mfc="none", mec="red", ms=7, mew=1.2)
            ax.annotate(p["name"], (p["x"], p["y"]), fontsize=6, color="red")
        else:
            ax.axvline(p["x"], color="red", ls="--", lw=0.7)
            ax.annotate(p["name"], (p["x"], hi[1]), fontsize=6, color="red")
    fig.colorbar(sc, ax=ax, label="pressure [Pa]", shrink=0.7)
    stamp = ax.text(1.0, 1.01, "", transform=ax.transAxes, ha="right", va="bottom", fontsize=9)
    ax.set_title(result.scene, fontsize=9, loc="left")

    def draw(k):
        sc.set_offsets(result.positions[k, solid])
        sc.set_array(result.pressures[k, solid])
        stamp.set_text(f"t = {result.times[k]:.3f} s")
        return sc, stamp

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(path, writer=writer, dpi=dpi)
    plt.close(fig)
    return path
