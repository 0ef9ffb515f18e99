import numpy as np
import pytest

from asp_gym.envs.observation3d import ObservationLayout3D


def bare_static(n):
    """The two arrays ObservationLayout3D.observe writes, for n parts (other keys are only copied)."""
    return {"part_features": np.zeros((n, 3), np.float32), "part_status": np.zeros((n, 2), np.int8)}


@pytest.mark.parametrize("n", [5, 12, 14])  # 14: above the precomputed flag tables (12 parts)
def test_status_flags_from_the_state_and_the_held_parts(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        state = int(rng.integers(1 << n))
        held = state & int(rng.integers(1 << n))
        static = bare_static(n)
        obs = ObservationLayout3D.observe(static, n, state, held)
        placed = np.array([(state >> i) & 1 for i in range(n)])
        held_flags = np.array([(held >> i) & 1 for i in range(n)])
        assert obs["part_features"][:, 0].tolist() == placed.tolist()
        assert obs["part_status"][:, 0].tolist() == (placed & (1 - held_flags)).tolist()
        assert obs["part_status"][:, 1].tolist() == held_flags.tolist()
        assert obs["part_status"].dtype == np.int8 and not static["part_status"].any()  # a copy
