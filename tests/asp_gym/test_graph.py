import numpy as np
from helpers import L, S
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from asp_gym import (
    Assembly,
    AssemblyGenerator,
    AssemblyGraph,
    InvalidAssemblyError,
    Part,
    surface_relation_matrix,
)


def test_relation_matrix_known_values():
    # long profile along x at y=0 (faces y=+10/-10, x=410/590); short profile along x stacked on top,
    # flush (faces y=30/10, x=470/530)
    a = Assembly((Part(L, 500, 0, 0), Part(S, 500, 20, 0)))
    r = surface_relation_matrix(a)
    assert r.shape == (8, 8)
    assert np.all(np.diag(r) == 0)
    assert r[0, 1] == 1 and r[1, 0] == 1  # same part
    # surface 0 = long top (y=10), surface 4 = short top (y=30): parallel, 0.02 m apart
    assert r[0, 4] == np.float32(0.02)
    # long top (y=10) vs short bottom (y=10): in contact, 0 m
    assert r[0, 6] == 0.0
    # long top vs short right face (x=530): orthogonal
    assert r[0, 5] == -1
    # long right face (x=590) vs short right face (x=530): 0.06 m
    assert r[1, 5] == np.float32(0.06)
    assert np.array_equal(r, r.T)


def _correspondence(a: Assembly, quarter_turns: int, mirror: bool):
    cx = round(float(np.mean([p.x_mm for p in a.parts])) / 10) * 10
    cy = round(float(np.mean([p.y_mm for p in a.parts])) / 10) * 10
    b = a.transformed(quarter_turns, mirror, (cx, cy))
    part_map = [b.parts.index(p.transformed(quarter_turns, mirror, (cx, cy))) for p in a.parts]

    def move(normal):
        axis = {"+x": (1, 0), "-x": (-1, 0), "+y": (0, 1), "-y": (0, -1)}[normal]
        x, y = axis
        if mirror:
            y = -y
        for _ in range(quarter_turns % 4):
            x, y = -y, x
        return {(1, 0): "+x", (-1, 0): "-x", (0, 1): "+y", (0, -1): "-y"}[(x, y)]

    index_b = {(s.part, s.normal): j for j, s in enumerate(b.surfaces)}
    surf_map = [index_b[(part_map[s.part], move(s.normal))] for s in a.surfaces]
    return b, part_map, surf_map



@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 12), st.integers(0, 3), st.booleans())
def test_graph_invariant_under_rotation_and_mirroring(seed, n, turns, mirror):
    a = AssemblyGenerator(min_parts=n, max_parts=n).sample(np.random.default_rng(seed))
    try:
        b, part_map, surf_map = _correspondence(a, turns, mirror)
    except InvalidAssemblyError:  # the turned layout left the table or entered the robot keep-out
        b = None
    assume(b is not None)  # hypothesis discards (and counts) such examples instead of passing them
    ga, gb = AssemblyGraph.from_assembly(a), AssemblyGraph.from_assembly(b)
    sm = np.array(surf_map)
    assert np.array_equal(gb.relation[np.ix_(sm, sm)], ga.relation)
    assert np.array_equal(gb.surface_type[sm], ga.surface_type)
    assert np.array_equal(gb.part_type[np.array(part_map)], ga.part_type)
    assert np.array_equal(np.array(part_map)[ga.surface_part], gb.surface_part[sm])
    # the multiset of relation values is unchanged too
    assert np.array_equal(np.sort(ga.relation, axis=None), np.sort(gb.relation, axis=None))


def test_part_features_carry_state():
    g = AssemblyGraph.from_assembly(Assembly((Part(L, 500, 0, 0), Part(S, 500, 20, 0))))
    f = g.part_features(0b10)
    assert f.tolist() == [[0, 1, 0], [1, 0, 1]]
    assert g.surface_features()[:, 1].tolist() == list(range(8))
