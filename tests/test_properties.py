"""Property tests of the public boundary: random and extreme values thrown at the scene
builders, `simulate`, `rollout` and the CLI give a ValueError or TypeError whose message
names what is wrong (SystemExit with a message from the CLI), or a finite result; never
another exception, never a traceback."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import jaxmps
from jaxmps import scenes
from jaxmps.app import casefile, cli

WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**9), 10**9),
    st.sampled_from([0, -0.0, 1e-300, 1e300, -1, True, False, None, "", "x", "1e3", [1.0]]),
    st.text(max_size=4),
)
NUMERIC_KEYS = (
    "rho",
    "nu",
    "gamma",
    "shift_coefficient",
    "courant_limit",
    "force_limit",
    "max_dt_ratio",
    "escape_limit",
    "cg_tol",
    "cg_maxiter",
    "collision_distance",
    "surface_beta",
)
# deterministic examples, so that CI runs the same ones every time
QUICK = settings(
    deadline=None,
    derandomize=True,
    phases=[Phase.explicit, Phase.generate, Phase.shrink],  # explain traces every line: slow
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def _explained(exc: BaseException, key: str, value) -> bool:
    text = str(exc)
    return bool(text) and (key in text or repr(value) in text or str(value) in text)


@settings(QUICK, max_examples=40)
@given(
    builder=st.sampled_from([scenes.hydrostatic, scenes.dam_break, scenes.sloshing]),
    key=st.sampled_from(NUMERIC_KEYS + ("l0",)),
    value=st.one_of(WILD, st.floats(1e-3, 1.0)),
)
def test_scene_builders_refuse_by_name_or_build_a_finite_scene(builder, key, value):
    if key == "l0" and isinstance(value, (int, float)) and 0 < value < 1e-3:
        value = -value  # a fine lattice is valid but slow to build: test its refusal instead
    try:
        s = builder(**{key: value})
    except (ValueError, TypeError) as exc:
        assert _explained(exc, key, value), str(exc)
        return
    leaves = [np.asarray(v) for v in (s.params.dt, s.params.rho, s.params.nu, s.params.gamma)]
    assert all(np.all(np.isfinite(v)) for v in leaves)
    assert s.config.n_fluid > 0 and np.all(np.isfinite(np.asarray(s.state.position)))


@pytest.fixture(scope="module")
def tank():
    return scenes.hydrostatic(width=0.2, depth=0.1, l0=0.025, settle=0)


RUN_VALUES = {
    "t_end": st.one_of(WILD, st.floats(1e-4, 0.01)),
    "dt": st.one_of(WILD, st.floats(1e-4, 2e-3)),
    "save_every": st.one_of(WILD, st.integers(1, 5)),
    "save_interval": st.one_of(WILD, st.floats(1e-3, 0.01)),
}


@settings(QUICK, max_examples=40)
@given(data=st.data())
def test_simulate_refuses_bad_arguments_or_runs_finite(tank, data):
    names = data.draw(st.lists(st.sampled_from(sorted(RUN_VALUES)), min_size=1, unique=True))
    kwargs = {name: data.draw(RUN_VALUES[name]) for name in names}
    t_end = kwargs.pop("t_end", 0.005)
    if isinstance(kwargs.get("dt"), (int, float)) and 0 < kwargs["dt"] < 1e-4:
        kwargs["dt"] = -kwargs["dt"]  # valid but a long run
    try:
        r = jaxmps.simulate(tank, t_end, progress=False, **kwargs)
    except (ValueError, TypeError) as exc:
        named = [k for k in (*kwargs, "t_end") if k in str(exc)]
        assert str(exc) and named, str(exc)
        return
    assert np.all(np.isfinite(r.pressures)) and math.isfinite(r.summary["run_time_s"])


@settings(QUICK, max_examples=8)
@given(n=st.one_of(WILD, st.integers(1, 2)))
def test_rollout_refuses_a_bad_step_count_or_runs(tank, n):
    try:
        state, diags = jaxmps.rollout(tank, n)
    except (ValueError, TypeError) as exc:
        assert "n_steps" in str(exc)
        return
    assert np.all(np.isfinite(np.asarray(state.pressure))) and len(diags.time) == n


@settings(QUICK, max_examples=60)
@given(key=st.sampled_from(NUMERIC_KEYS), value=WILD.map(str))
def test_cli_set_values_are_refused_with_a_message_or_build_the_scene(key, value):
    """Up to the run: what `jaxmps run SCENE --set KEY=VALUE` parses and builds (the run
    itself is the same `simulate` as above; the tank on its lattice, settle=0)."""
    argv = ["run", "hydrostatic", "--set", f"{key}={value}", "--set", "settle=0"]
    args = cli.build_parser().parse_args(argv)
    try:
        case, _ = cli.case_for_args(args)
        scene = casefile.build_scene(case)
    except (SystemExit, casefile.CaseError) as exc:
        text = str(exc.code if isinstance(exc, SystemExit) else exc)
        assert key in text or value in text, text
        return
    assert np.isfinite(float(scene.params.dt)) and scene.config.n_fluid > 0
