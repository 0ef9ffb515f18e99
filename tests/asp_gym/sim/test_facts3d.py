"""Support facts of a layout (asp_gym.sim.facts3d) against the data model's."""

import numpy as np

from asp_gym.sim.facts3d import contact_facts, poses_of, support_facts3d


def _frame():
    from asp_gym.assembly3d import Assembly3D, Part3D
    from asp_gym.parts import PartType

    return Assembly3D((
        Part3D(PartType.POST, 500, -60, 50, (0, 1, 0)),
        Part3D(PartType.POST, 500, 60, 50, (0, 1, 0)),
        Part3D(PartType.LONG_PROFILE, 500, 0, 110, (0, 0, 1)),
        Part3D(PartType.SHORT_PROFILE, 630, 0, 10),
        Part3D(PartType.ANGLE_BRACKET, 520, -60, 10),
    ))


def test_contact_facts_of_poses_match_the_data_model():
    a = _frame()
    nb, grounded = contact_facts(poses_of(a))
    n = a.num_parts
    touching = np.asarray(a.touching)
    assert all(((int(nb[i]) >> j) & 1) == touching[i, j] for i in range(n) for j in range(n))
    assert list(grounded) == [bool(a.on_table[i]) and a.parts[i].type != 2 for i in range(n)]


def test_support_facts_read_the_assembly():
    a = _frame()
    nb, grounded = support_facts3d(a, poses_of(a))
    nb2, grounded2 = contact_facts(poses_of(a))
    assert np.array_equal(nb, nb2) and np.array_equal(grounded, grounded2)
    assert not grounded[[i for i, p in enumerate(a.parts) if p.type == 2]].any()  # a bracket is never grounded
