"""Package data `a1_brax.policies`: the shipped policies, <task>.msgpack (read through a1_brax.resources)."""
