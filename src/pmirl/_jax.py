"""JAX set-up shared by the library: float64 everywhere (DESIGN.md, "Known traps")."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

__all__ = ["jax", "jnp"]
