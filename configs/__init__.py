"""Package data `a1_brax.configs`: base.toml, <task>.toml and profiles/ (read through a1_brax.resources)."""
