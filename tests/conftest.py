import gc
import os

# The tests check what the solver computes, not how fast: compile them without LLVM's
# optimisation passes. The suite's time is mostly XLA:CPU compilation (two gradient tests
# alone: 36 -> 25 s; the suite 640 -> 476 s); the few steps each test runs barely notice it.
# Benchmarks, the experiments and users keep the default. Set before jax starts its backend
# (and inherited by the notebooks' kernels).
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0"
    ).strip()

# Compiled programs persist between runs of the suite, in JAX's compilation cache (keyed by
# the program, the XLA flags above, the jax version and the machine; what runs is the
# executable XLA built, so results are the same). On an unchanged tree a re-run took 169 s
# instead of 437 s; a fresh machine (CI) gains nothing (413 s with a cold cache). The CLI's
# tests use it too (jaxmps/driver/compile_cache.py keeps a directory JAX already has). Off with
# JAX_ENABLE_COMPILATION_CACHE=false; the directory is emptied once it passes 2 GB.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    import shutil
    from pathlib import Path

    _cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "jaxmps"
    _cache = _cache / "xla-tests"
    if sum(f.stat().st_size for f in _cache.glob("*") if f.is_file()) > 2**31:
        shutil.rmtree(_cache, ignore_errors=True)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(_cache)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jax  # noqa: E402
import numpy as np
import pytest

import jaxmps  # noqa: F401

# the operator tests compare against float64 references before any scene is built
jax.config.update("jax_enable_x64", True)


def brute_force(position, n_active: int, radius: float) -> list[list[int]]:
    """For each active i: sorted j != i with |r_ij| < radius."""
    x = np.asarray(position)
    d2 = ((x[:n_active, None, :] - x[None, :, :]) ** 2).sum(-1)
    return [
        sorted(int(j) for j in np.nonzero(d2[i] < radius**2)[0] if j != i) for i in range(n_active)
    ]


def table_sets(table) -> list[list[int]]:
    index, mask = np.asarray(table.index), np.asarray(table.mask)
    return [sorted(index[i][mask[i]].tolist()) for i in range(index.shape[0])]


def fluid_only_config(x, l0: float, **overrides):
    """A Config of fluid particles only in a box around the unit lattices of the tests."""
    from jaxmps.core.config import Config

    base = dict(
        n_fluid=len(x), n_wall=0, n_dummy=0, l0=l0, domain_lo=(-0.5, -0.5), domain_hi=(2.1, 2.1)
    )
    return Config.create(**{**base, **overrides})


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs():
    """Free the compiled programs after a test module once the process holds many.

    XLA:CPU maps ~1,500 memory regions per compiled rollout and Linux allows 65,530 per
    process (vm.max_map_count): without this the full suite aborts inside the compiler
    (measured: 621 maps at start, +1,500 per compiled dam-break rollout; jax.clear_caches()
    brings them back to ~700)."""
    yield
    maps = "/proc/self/maps"
    if os.path.exists(maps):
        with open(maps) as f:
            if sum(1 for _ in f) > 30_000:
                jax.clear_caches()
                gc.collect()


@pytest.fixture(scope="session")
def jit_step():
    return jax.jit(jaxmps.step, static_argnums=0)


# A scene small enough to compile and run in seconds, shared by the case-file, restart and
# output tests (the same Config and save_every, so its compiled chunk is reused in-process).
TINY_CASE = """\
description = "tiny tank at rest for tests"
method = "sun"
l0 = 0.02
t_end = {t_end}

[scene]
name = "hydrostatic"
width = 0.1
depth = 0.1

[[probes]]
type = "pressure"
name = "p_bottom"
x = 0.05
y = 0.0

[[probes]]
type = "level"
name = "h_mid"
x = 0.05

[output]
save_every = 2

[[experiment]]
file = "record.csv"
probe = "p_bottom"
label = "a record"
time_scale = 2.0
value_scale = 1000.0
"""


@pytest.fixture
def tiny_case(tmp_path):
    """Write the tiny case (t_end = 5 steps of 2) and a record next to it; returns its path."""

    def write(t_end: float = 0.02, name: str = "tiny.toml"):
        (tmp_path / "record.csv").write_text("# a fake record\nt,p\n0.0,0.5\n0.01,1.0\n")
        path = tmp_path / name
        path.write_text(TINY_CASE.format(t_end=t_end))
        return path

    return write
