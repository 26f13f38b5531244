"""a1_brax/tally.py: the per-episode sums both engines keep, alike in numpy and jax."""

import jax.numpy as jnp
import numpy as np

from a1_brax import rewards
from a1_brax.tally import start_tally, tally_results, tally_step


def test_the_tally_sums_each_world_up_to_its_first_end_alike_in_numpy_and_jax():
    """The sums both engines keep (MJX in its scan, native MuJoCo on the host): world 0 runs two
    steps, world 1 falls at its first; nothing counts after a world's end."""
    start = np.array([[0.0, 0.0], [1.0, 2.0]])
    for xp in (np, jnp):
        tally = start_tally(xp.asarray(start), xp=xp)
        for t, ended in enumerate(([False, True], [True, True])):
            one = lambda values: xp.asarray(values)
            tally = tally_step(
                tally, t, 0.5, reward=one([1.0, 2.0]), fell=one([0.0, 1.0]), ended=one(ended),
                tracked=one([0.5, 0.25]), penetration=one([0.01 * (t + 1), 0.0]), knee=one([1.0, 0.0]),
                xy=xp.asarray(start) + t + 1, terms={k: one([1.0, 2.0]) for k in rewards.TERMS},
                errors=[one([0.1, 0.2])] * 3, xp=xp)
        out = tally_results(tally, start, np.zeros(2))
        np.testing.assert_allclose(out["steps"], [2, 1])
        np.testing.assert_allclose(out["return"], [2.0, 2.0])
        np.testing.assert_allclose(out["discounted_return"], [1.5, 2.0])
        np.testing.assert_allclose(out["fell"], [0.0, 1.0])
        np.testing.assert_allclose(out["distance_x"], [2.0, 1.0])
        np.testing.assert_allclose(out["distance_y"], [2.0, 1.0])
        np.testing.assert_allclose(out["max_penetration"], [0.02, 0.0], rtol=1e-6)
        np.testing.assert_allclose(out["knee_steps"], [2.0, 0.0])
        np.testing.assert_allclose(out["mean_tracked_velocity"], [0.5, 0.25])
        np.testing.assert_allclose(out["tracking_error_wz"], [0.1, 0.2], rtol=1e-6)
        np.testing.assert_allclose(out["reward/velocity"], [2.0, 2.0])
        assert not {"alive", "x", "y"} & set(out)
