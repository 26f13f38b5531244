"""Package data `a1_brax.assets`: one folder of MJCF files per robot model (read through a1_brax.resources)."""
