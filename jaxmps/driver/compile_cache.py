"""A persistent compilation cache, so that a scene compiles once per machine, not once per run.

XLA:CPU takes seconds to compile a chunk of steps (the default dam break: 1.3 s to trace and
lower `run_steps`, 6.4 s to compile it; a 7k-particle sun step ~13 s, a value+grad rollout
20-40 s), and every new process (a CLI run, a restart, a notebook kernel) compiled it again.
JAX can keep the compiled executables on disk: `enable` points its persistent cache at a
directory, and a later process that lowers the same program (same scene shape, capacities,
switches, dtype, XLA flags, jax/jaxlib version and machine) loads it instead of compiling.
Only the compile is skipped: the program is still traced and lowered, and the executable is
the one XLA built, so results are identical.

The CLI enables it by default (`jaxmps run --no-cache` to switch it off, `--cache-dir DIR`
or JAXMPS_CACHE_DIR to move it); from Python call `jaxmps.driver.compile_cache.enable()` before the
first compile. The directory grows by ~0.3-1 MB per distinct program and is never pruned;
delete it to reclaim the space. It is trusted input (JAX: whoever can write to it can run
code in your process): `enable` creates it private (mode 0700) and refuses a directory that
another user owns or that others may write to.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
from jax import monitoring

ENV = "JAXMPS_CACHE_DIR"
# programs faster to compile than this are not written (JAX's default: 1 s); the step's
# small helper programs (the scene's first search, ~0.5 s) still pay to be cached
MIN_COMPILE_TIME_S = 0.5

_HIT = "/jax/compilation_cache/cache_hits"
_WRITE = "/jax/compilation_cache/cache_misses"  # recorded when an entry is written
_SAVED = "/jax/compilation_cache/compile_time_saved_sec"
_counts = {"hits": 0, "writes": 0, "saved_s": 0.0}
_listening = False


class CacheError(ValueError):
    """A compile-cache directory that is not private to the user."""


def _private(path: Path) -> Path:
    """`path`, created with mode 0700 if missing; refused (CacheError) if another user owns
    it or group or others may write to it: a program loaded from it runs in this process."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    info = path.stat()
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        raise CacheError(
            f"the compile cache {path} belongs to another user; whoever can write to it can run "
            "code in this process: use a directory of your own (--cache-dir, JAXMPS_CACHE_DIR) "
            "or --no-cache"
        )
    if info.st_mode & 0o022:
        raise CacheError(
            f"the compile cache {path} may be written by others (mode {info.st_mode & 0o777:o}); "
            f"whoever can write to it can run code in this process: chmod 700 {path}, use "
            "another directory (--cache-dir, JAXMPS_CACHE_DIR) or --no-cache"
        )
    return path


def default_directory() -> Path:
    """$JAXMPS_CACHE_DIR, else $XDG_CACHE_HOME/jaxmps/xla, else ~/.cache/jaxmps/xla."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxmps" / "xla"


def _event(name: str, **_) -> None:
    if name == _HIT:
        _counts["hits"] += 1
    elif name == _WRITE:
        _counts["writes"] += 1


def _duration(name: str, seconds: float, **_) -> None:
    if name == _SAVED:
        _counts["saved_s"] += seconds


def enable(directory: str | os.PathLike | None = None) -> Path:
    """Turn on JAX's persistent compilation cache in `directory` (default_directory() if None)
    and return the directory in use. A directory already configured for JAX (the
    JAX_COMPILATION_CACHE_DIR variable, or jax.config) is kept when `directory` is None.
    Takes effect for every program compiled after the call, in this process. The directory
    must be private to the user (created so if missing; CacheError otherwise)."""
    global _listening
    current = jax.config.jax_compilation_cache_dir
    if directory is None and current:
        path = _private(Path(current))
    else:
        path = Path(directory).expanduser() if directory is not None else default_directory()
        jax.config.update("jax_compilation_cache_dir", str(_private(path)))
    if jax.config.jax_persistent_cache_min_compile_time_secs == 1.0:  # JAX's default
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    if not _listening:
        monitoring.register_event_listener(_event)
        monitoring.register_event_duration_secs_listener(_duration)
        _listening = True
    return path


def disable() -> None:
    """Compile every program afresh in this process, whatever cache directory JAX was given.
    Call it before the first compile: JAX decides once per process whether it uses a cache."""
    jax.config.update("jax_enable_compilation_cache", False)


def statistics() -> dict:
    """Since this process enabled the cache: programs loaded from it ("hits"), programs
    compiled and written to it ("writes"), and the compile seconds the hits saved."""
    return dict(_counts)
