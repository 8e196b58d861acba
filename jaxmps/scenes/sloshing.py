"""Sloshing in a rectangular tank moved by a prescribed motion (simulated in the tank frame)."""

from __future__ import annotations

import math

import numpy as np

from jaxmps.core import presets
from jaxmps.scenes._build import (
    Entry,
    Scene,
    cells_across,
    checked_numbers,
    fluid_block,
    require,
    tank_scene,
)


def natural_frequency(length: float, depth: float, mode: int = 1, g: float = 9.81) -> float:
    """Linear sloshing frequency omega_n, omega_n^2 = (n pi g / L) tanh(n pi h / L) [rad/s]."""
    k = mode * math.pi / length
    return math.sqrt(g * k * math.tanh(k * depth))


def standing_wave_frequency(
    length: float, depth: float, amplitude: float, mode: int = 1, g: float = 9.81
) -> float:
    """The frequency of a standing wave of finite amplitude A (the first-order elevation
    A cos(kx)) to second order in kA, after Tadjbakhsh & Keller (1960, J. Fluid Mech. 8:442):

        omega = omega_n [1 + (kA)^2 (9 T^-4 - 12 T^-2 - 3 - 2 T^2) / 64],   T = tanh(kh),

    k = n pi / L; in deep water (T -> 1) omega_n (1 - (kA)^2/8), Rayleigh's result. The
    expansion needs kA small against (kh)^2 (it fails in shallow water, where T^-4 grows)."""
    k = mode * math.pi / length
    t = math.tanh(k * depth)
    correction = (9 / t**4 - 12 / t**2 - 3 - 2 * t**2) / 64
    return natural_frequency(length, depth, mode, g) * (1 + (k * amplitude) ** 2 * correction)


@checked_numbers
def sloshing(
    length: float = 1.0,
    depth: float = 0.5,
    height: float | None = None,
    l0: float | None = None,
    *,
    motion=None,
    initial_wave: float = 0.0,
    dt: float | None = None,
    gravity: float = 9.81,
    rho: float = 1000.0,
    nu: float = 1.0e-6,
    method: str | dict = presets.DEFAULT,
    **options,
) -> Scene:
    """A tank `length` long filled to `depth`, walls `height` high (default 2 depth), moved by
    `motion` (jaxmps.core.motion.Sway/Heave/Pitch/Sampled, or None).

    initial_wave = A starts the first sloshing mode with amplitude A, eta(x, t) =
    A cos(pi x / L) sin(omega1 t): the surface is flat at t = 0 and the particles carry the
    linear-theory velocity u = grad phi, phi = A omega1 / (k sinh(k h)) cosh(k y) cos(k x),
    k = pi / L. (A lattice of spacing l0 cannot represent a surface displacement smaller than
    l0, and stretching columns instead changes the density, which the PPE then undoes; a
    velocity field of the mode has neither problem.) l0 defaults to length/50; `probes`,
    `method` and `options` as for the other scenes.
    """
    require(length > 0 and depth > 0, f"length and depth must be > 0, got {length}, {depth}")
    if height is None:
        height = 2 * depth
    if l0 is None:
        l0 = length / 50
    require(l0 > 0, f"l0 must be > 0, got {l0}")
    require(2 * l0 <= min(length, depth), f"l0 = {l0} m is too large for the tank")
    require(abs(initial_wave) < 0.5 * depth, "initial_wave must be smaller than depth/2")
    nx = cells_across(length, l0, "tank length")
    ny = cells_across(depth, l0, "water depth")
    ty = math.ceil(height / l0 - 1e-9)
    require(
        (depth + abs(initial_wave)) < ty * l0,
        f"the water ({depth} m) does not fit under the walls ({height} m)",
    )
    fluid = fluid_block(0.0, 0.0, nx, ny, l0)
    k = math.pi / (nx * l0)
    omega1 = natural_frequency(nx * l0, ny * l0, g=gravity)
    amp = initial_wave * omega1 / math.sinh(k * ny * l0)
    x, y = fluid[:, 0], fluid[:, 1]
    velocity = amp * np.stack(
        [-np.cosh(k * y) * np.sin(k * x), np.sinh(k * y) * np.cos(k * x)], axis=1
    )
    return tank_scene(
        "sloshing",
        fluid,
        (nx, ty),
        l0,
        method,
        options,
        u_ref=2 * math.sqrt(gravity * depth),
        meta=dict(depth=ny * l0, initial_wave=initial_wave, omega1=omega1),
        dt=dt,
        physics=dict(gravity=(0.0, -gravity), rho=rho, nu=nu, motion=motion),
        fluid_velocity=velocity,
    )


def command_line_defaults(overrides: dict) -> dict:
    """`jaxmps run sloshing`: a sway at the first natural period unless told otherwise
    (the shorthands --set amplitude=, period=, ramp=), with pressure gauges on both walls and at the
    bottom and level gauges at both walls."""
    from jaxmps.core.motion import Sway
    from jaxmps.core.probes import LevelProbe, PressureProbe

    o = dict(overrides)
    length = o.get("length", 1.0)
    depth = o.get("depth", 0.5)
    omega = natural_frequency(length, depth)
    period = o.pop("period", 2 * 3.141592653589793 / omega)
    amplitude = o.pop("amplitude", 0.005 * length)
    ramp = o.pop("ramp", period)
    if o.get("motion") is None and not o.get("initial_wave"):
        o["motion"] = Sway(amplitude, 2 * 3.141592653589793 / period, 0.0, ramp)
    o.setdefault(
        "probes",
        (
            PressureProbe("p_left", 0.0, 0.5 * depth),
            PressureProbe("p_right", length, 0.5 * depth),
            PressureProbe("p_bottom", 0.5 * length, 0.0),
            LevelProbe("eta_left", 0.0),
            LevelProbe("eta_right", length),
        ),
    )
    return o


ENTRIES = {
    "sloshing": Entry(
        sloshing,
        3.0,
        shorthands=("amplitude", "period", "ramp"),
        command_line=command_line_defaults,
    )
}
