"""JAX set-up shared by the library: 64-bit floats, for the whole process.

**``import pmirl`` sets ``jax_enable_x64`` to True for the whole Python process**, so JAX code a
user runs beside pmirl also gets float64 (and int64) by default from then on. This is on
purpose, and it is not scoped to pmirl's own calls (``with jax.enable_x64(True):``, which JAX
0.10 offers as a thread-local context manager), because scoping is not safe here:

- the likelihood (eq. 2.5) sums thousands of log probabilities and the optimizers and interval
  methods compare differences of it near the optimum; in float32 those differences drown in
  rounding (profile intervals, Hessians and the optimizers' stopping rules break);
- pmirl keeps JAX arrays across calls (an ``Objective`` holds its data as device arrays, jitted
  functions are cached and reused): an array made inside a scoped block and used after it, or
  a function compiled under one setting and called under the other, would silently change
  precision or recompile;
- other parts (the population models through NumPyro) need float64 throughout.

If you need float32 JAX in the same process, run pmirl in its own process. Switching x64 off
after ``import pmirl`` makes pmirl's fits refuse to run (:func:`require_x64`) rather than
silently compute in float32.

**Compilations are cached on disk** (JAX's persistent compilation cache), so a second run of a
command loads its compiled objectives instead of compiling them again (compiling is most of
the time of a short study on a CPU, docs/speed.md). The cache lives in
``$XDG_CACHE_HOME/pmirl/jax`` (``~/.cache/pmirl/jax`` by default); the environment variable
``PMIRL_JAX_CACHE`` names another folder, or switches the cache off with ``off`` (also ``0``,
``no``, ``false`` or empty). A cache folder set for JAX itself (``JAX_COMPILATION_CACHE_DIR``
or ``jax.config.update("jax_compilation_cache_dir", ...)`` before ``import pmirl``) is left
as it is. Like x64, the setting is process-wide (module docstring above). Entries hold
compiled code only, never data; deleting the folder is always safe.
"""

import os
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

CACHE_ENV = "PMIRL_JAX_CACHE"
"""Environment variable: the compilation cache folder, or ``off`` to switch the cache off."""
CACHE_OFF = ("", "0", "off", "no", "false", "none")
"""Values of :data:`CACHE_ENV` (any case) that switch the cache off."""
MIN_COMPILE_SECONDS = 0.0
"""Only compilations that took longer are cached: none is left out. JAX's default, 1 s, would
cache none of pmirl's (each compiles in 0.1 to 0.5 s on a CPU, and a study makes dozens), and
0.05 s left out the ~500 small executables of NumPyro's eagerly vmapped NUTS initialisation
(~9 ms each): caching them took the demo's hierarchical fit from 22 to 14 s (docs/speed.md)."""


def default_cache_dir(environ=os.environ) -> Path:
    """``$XDG_CACHE_HOME/pmirl/jax`` (``~/.cache/pmirl/jax`` without ``XDG_CACHE_HOME``)."""
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pmirl" / "jax"


def cache_dir_setting(environ=os.environ) -> Path | None:
    """The cache folder :data:`CACHE_ENV` asks for (its default when unset); None: off."""
    value = environ.get(CACHE_ENV)
    if value is None:
        return default_cache_dir(environ)
    if value.strip().lower() in CACHE_OFF:
        return None
    return Path(value).expanduser()


def configure_compilation_cache(path: Path | None) -> Path | None:
    """Use ``path`` as JAX's persistent compilation cache (None: leave it off).

    A folder already configured for JAX wins. A folder that cannot be created is reported
    (a warning) and the cache stays off: a cache must never stop a run.

    Returns:
        The cache folder in use, or None.
    """
    current = jax.config.jax_compilation_cache_dir
    if current:
        return Path(current)
    if path is None:
        return None
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        warnings.warn(
            f"pmirl: no JAX compilation cache ({error}); set {CACHE_ENV} to a writable folder "
            f"or to 'off'",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    jax.config.update("jax_compilation_cache_dir", str(path))
    return path


CACHE_DIR = configure_compilation_cache(cache_dir_setting())
"""The compilation cache folder of this process (None: off)."""


def require_x64() -> None:
    """Raise RuntimeError if JAX's 64-bit mode was switched off after ``import pmirl``."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "JAX 64-bit mode (jax_enable_x64) was switched off after import pmirl; pmirl's "
            "likelihoods need float64: call jax.config.update('jax_enable_x64', True) again, "
            "or run pmirl in a process of its own"
        )


__all__ = ["CACHE_DIR", "jax", "jnp", "require_x64"]
