import numpy as np
import pytest

from asp_gym.assembly import Assembly, Part
from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.graph import AssemblyGraph
from asp_gym.graph3d import AssemblyGraph3D, surface_relations_3d
from asp_gym.parts import PartType as T

STAND = (0, 1, 0)  # local x (the profile's long axis) -> world -z


def bridge(dx=0.0):
    """Two 100 mm posts 160 mm apart and a long profile resting on both tops (z 100-120 mm)."""
    return Assembly3D([Part3D(T.POST, 500 + dx, 0, 50, STAND), Part3D(T.POST, 500 + dx, 160, 50, STAND),
                       Part3D(T.LONG_PROFILE, 500 + dx, 80, 110, (0, 0, 1))])


def surface(a, part, normal):
    return next(j for j, s in enumerate(a.surfaces) if s.part == part and s.normal == normal)


def test_six_surfaces_per_part_and_the_3d_relations():
    a = bridge()
    g = AssemblyGraph3D.from_assembly(a)
    assert g.num_parts == 3 and g.num_surfaces == 18 and g.relation.shape == (18, 18)
    assert g.surface_part.tolist() == [i for i in range(3) for _ in range(6)]
    beam = int(np.flatnonzero(a.part_types == int(T.LONG_PROFILE))[0])
    post = next(i for i in range(3) if i != beam)
    top, bottom = surface(a, post, "+z"), surface(a, beam, "-z")
    assert g.relation[top, bottom] == 0.0 and g.relation_axis[top, bottom] == 3  # the beam rests on the post
    assert g.relation[surface(a, beam, "+z"), top] == pytest.approx(0.02)  # 120 mm vs 100 mm
    assert g.relation[surface(a, post, "-z"), surface(a, beam, "+z")] == pytest.approx(0.12)
    assert g.relation[top, surface(a, beam, "+x")] == -1.0 and g.relation_axis[top, surface(a, beam, "+x")] == 0
    assert g.relation[top, surface(a, post, "+x")] == 1.0  # same part
    assert g.relation_axis[top, surface(a, post, "-z")] == 3 and g.relation_axis[top, surface(a, post, "+y")] == 0
    # x faces of different parts: the beam's +x face (x = 510) and the post's -x face (x = 490)
    assert g.relation[surface(a, beam, "+x"), surface(a, post, "-x")] == pytest.approx(0.02)
    assert g.relation_axis[surface(a, beam, "+x"), surface(a, post, "-x")] == 1
    assert np.all(np.diag(g.relation) == 0) and np.all(np.diag(g.relation_axis) == 0)
    assert np.array_equal(g.relation, g.relation.T) and np.array_equal(g.relation_axis, g.relation_axis.T)
    assert not g.relation.flags.writeable and not g.relation_axis.flags.writeable


def test_axis_code_is_zero_exactly_on_orthogonal_pairs_and_the_diagonal():
    a = bridge()
    rel, axes = surface_relations_3d(a)
    normals = np.array(["xyz".index(s.normal[1]) for s in a.surfaces])
    parallel = normals[:, None] == normals[None, :]
    np.fill_diagonal(parallel, False)
    assert np.array_equal(axes != 0, parallel)
    assert np.array_equal(axes[parallel], normals[np.nonzero(parallel)[0]] + 1)
    part = np.array([s.part for s in a.surfaces])
    other = part[:, None] != part[None, :]
    assert np.all(rel[other & ~parallel] == -1.0) and np.all(rel[other & parallel] >= 0.0)


def test_translation_invariant():
    g, h = AssemblyGraph3D.from_assembly(bridge()), AssemblyGraph3D.from_assembly(bridge(dx=50.0))
    assert np.array_equal(g.relation, h.relation) and np.array_equal(g.relation_axis, h.relation_axis)
    assert np.array_equal(g.surface_type, h.surface_type)


def test_flat_assembly_on_the_table_keeps_the_flat_side_relations():
    flat = Assembly([Part(T.LONG_PROFILE, 500, 0, 0), Part(T.SHORT_PROFILE, 500, 40, 90),
                     Part(T.ANGLE_BRACKET, 470, 20, 0)])
    a3 = Assembly3D.from_flat(flat)
    assert [p.type for p in a3.parts] == [p.type for p in flat.parts]  # same canonical numbering
    g2, g3 = AssemblyGraph.from_assembly(flat), AssemblyGraph3D.from_assembly(a3)
    index = [surface(a3, s.part, s.normal) for s in flat.surfaces]
    assert np.allclose(g3.relation[np.ix_(index, index)], g2.relation, atol=1e-7)
    part_features = g3.part_features(0b101)
    assert part_features[:, 0].tolist() == [1.0, 0.0, 1.0] and part_features[:, 2].tolist() == [0.0, 1.0, 2.0]


def test_a_flat_assembly_is_refused():
    with pytest.raises(TypeError, match="expected an Assembly3D"):
        AssemblyGraph3D.from_assembly(Assembly([Part(T.LONG_PROFILE, 500, 0, 0)]))
