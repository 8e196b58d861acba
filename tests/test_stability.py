"""Short versions of the stability suite (experiments/validation/stability.py): extreme but legal
cases
run clean, and illegal ones are refused with the limit named."""

import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.post import validation


def test_inviscid_layer_three_particles_deep_stays_at_rest():
    s = scenes.sloshing(length=0.2, depth=0.03, l0=0.01, nu=0.0)
    r = jaxmps.simulate(s, 60 * float(s.params.dt), progress=False, save_every=20)
    d = r.diagnostics
    assert int(np.bitwise_or.reduce(d["flags"])) == 0
    assert np.max(d["density_max"]) < 1.5
    energy = validation.fluid_energy(r)
    assert energy[-1] <= energy[0] + 1e-3 * abs(energy[0])
    assert np.max(d["u_max"]) < 0.1 * np.sqrt(9.81 * s.meta["depth"])


def test_courant_half_survives_when_the_limit_is_raised_and_is_refused_otherwise():
    fast = scenes.dam_break(l0=0.146 / 10, courant_limit=0.5)
    dt = 0.5 * fast.config.l0 / fast.meta["u_ref"]
    r = jaxmps.simulate(fast, 40 * dt, dt=dt, progress=False, save_every=20)
    assert int(np.bitwise_or.reduce(r.diagnostics["flags"])) == 0
    with pytest.raises(ValueError, match="Courant number 0.500 > 0.2"):
        jaxmps.simulate(scenes.dam_break(l0=0.146 / 10), 40 * dt, dt=dt, progress=False)
