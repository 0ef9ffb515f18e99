"""The observation builder of AssemblySeq-v0: padded arrays in metres, read-only templates, fresh copies."""

import numpy as np
from toys import toy_assemblies

from asp_gym.envs.observation import ObservationLayout
from asp_gym.geometry import part_workspace_m, surface_contact_m
from asp_gym.sim.robot import get_robot


def test_static_arrays_are_padded_metres():
    robot = get_robot("iiwa7_offset")
    layout = ObservationLayout(5, robot, workspace_features=True, geometry_features=True)
    space = layout.space()
    a = toy_assemblies()[1]  # three long profiles stacked flush in y, 12 surfaces
    g, static = layout.static(a)
    n, m = g.num_parts, g.num_surfaces
    assert (layout.max_surfaces, n, m) == (20, 3, 12)
    np.testing.assert_array_equal(static["part_workspace"][:n], part_workspace_m(a, robot))
    np.testing.assert_array_equal(static["surface_contact"][:m, :m], surface_contact_m(a))
    assert not static["part_workspace"][n:].any() and not static["surface_relation"][m:].any()
    # the outer profiles' long faces are 0.02 m apart across the middle one: metres, not cm
    assert np.isclose(static["surface_relation"][:m, :m], 0.02).any()
    assert float(static["surface_relation"].max()) <= 1.0 and static["surface_mask"].sum() == m
    assert all(not v.flags.writeable for v in static.values())
    obs = layout.observe(static, n, 0b101)
    assert space.contains(obs)
    np.testing.assert_array_equal(obs["part_features"][:n, 0], [1, 0, 1])
    assert obs["part_features"][:n, 0].base is not static["part_features"]  # a copy: the template stays
    assert not static["part_features"][:, 0].any()


def test_optional_keys_and_many_parts():
    layout = ObservationLayout(14, get_robot(None))
    assert set(layout.space().spaces) == {"part_features", "part_mask", "surface_features", "surface_mask",
                                          "surface_part", "surface_relation"}
    a = toy_assemblies()[3]
    _, static = layout.static(a)
    obs = layout.observe(static, a.num_parts, 0b1001)
    np.testing.assert_array_equal(obs["part_features"][:4, 0], [1, 0, 0, 1])
    # above 12 parts the flags are computed per call (no 2**n table)
    flags = ObservationLayout.observe({"part_features": np.zeros((14, 3), np.float32)}, 13, (1 << 12) | 1)
    assert flags["part_features"][:13, 0].tolist() == [1] + [0] * 11 + [1]
