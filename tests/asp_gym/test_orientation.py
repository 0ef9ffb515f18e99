import itertools

import numpy as np
import pytest

from asp_gym.orientation import ORIENTATIONS, Orientation


def test_there_are_24_proper_rotations_each_with_one_canonical_triple():
    assert len(ORIENTATIONS) == 24 and len(set(ORIENTATIONS)) == 24
    for o in ORIENTATIONS:
        m = o.matrix
        assert round(np.linalg.det(m)) == 1 and (m @ m.T == np.eye(3)).all()
        assert Orientation.from_quarter_turns(*o.quarter_turns) == o
    seen = {Orientation.from_quarter_turns(*t) for t in itertools.product(range(4), repeat=3)}
    assert seen == set(ORIENTATIONS)


def test_rotations_are_right_handed_and_applied_x_then_y_then_z():
    assert Orientation.from_quarter_turns(0, 0, 1).apply((1, 0, 0)) == (0, 1, 0)
    assert Orientation.from_quarter_turns(1, 0, 0).apply((0, 1, 0)) == (0, 0, 1)
    assert Orientation.from_quarter_turns(0, 1, 0).apply((0, 0, 1)) == (1, 0, 0)
    # x first: x-turn leaves (1,0,0) alone, then z-turn maps it to +y
    assert Orientation.from_quarter_turns(1, 0, 1).apply((1, 0, 0)) == (0, 1, 0)
    assert Orientation.from_quarter_turns(-1, 5, 2) == Orientation.from_quarter_turns(3, 1, 2)


def test_world_axis_and_compose():
    stand = Orientation.from_quarter_turns(0, 1, 0)
    assert stand.world_axis(0) == (2, -1) and not stand.is_yaw
    assert Orientation.from_quarter_turns(0, 0, 3).is_yaw
    assert stand.compose(Orientation.identity()) == stand
    assert Orientation.from_quarter_turns(0, 0, 1).compose(Orientation.from_quarter_turns(0, 0, 3)) == \
        Orientation.identity()


def test_a_matrix_that_is_not_a_rotation_is_refused():
    with pytest.raises(ValueError, match="not an axis-aligned rotation"):
        Orientation(((1, 0, 0), (0, 1, 0), (0, 0, -1)))
