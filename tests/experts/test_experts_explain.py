"""explain_infeasible: tiny cases with known answers, then properties on generated assemblies and random
tables -- agreement with the exact expert and brute force, every largest placeable set replayed through
the env, every reason checked against the validity table."""

from __future__ import annotations

import argparse
import functools
import json
import operator

import gymnasium as gym
import numpy as np
import pytest
from helpers import flanked, t_joint_with_bracket
from hypothesis import given, settings
from hypothesis import strategies as st

import asp_gym  # noqa: F401  (registers the env)
import experts
from asp_gym import Assembly, AssemblyGenerator, Part, PartType, ValidityTable
from asp_gym.core import FailureReason, parts_from_state, state_from_parts
from asp_gym.sim.checker import PlacementChecker
from experts import InfeasibilityKind, explain_infeasible

S, L, B = PartType.SHORT_PROFILE, PartType.LONG_PROFILE, PartType.ANGLE_BRACKET


def line_of_four() -> Assembly:
    """Four long profiles end to end along x, centres 50, 68, 86 and 104 cm from the base: the last two
    are out of the arm's reach."""
    return Assembly((Part(L, 500, 0, 0), Part(L, 680, 0, 0), Part(L, 860, 0, 0), Part(L, 1040, 0, 0)))


def stack_of_three() -> Assembly:
    """Three flush long profiles side by side (the middle one is part 0): a gripper closing across an
    outer profile always hits the middle one, and the outer ones touch only the middle one."""
    return Assembly((Part(L, 500, 0, 0), Part(L, 500, 20, 0), Part(L, 500, -20, 0)))


def stack(n: int) -> Assembly:
    """``n`` flush long profiles side by side (connected; geometry only matters for the radii)."""
    return Assembly(tuple(Part(L, 500, 20 * i, 0) for i in range(n)))


def table_of(n, neighbours, first, variants) -> ValidityTable:
    """A synthetic table: per part its neighbour list, first-allowed flag and variants (None =
    unreachable, else the blocking parts)."""
    k = max(1, max(len(v) for v in variants))
    reach = np.zeros((n, k), dtype=bool)
    blocked = np.zeros((n, k), dtype=np.int64)
    for a, vs in enumerate(variants):
        for j, v in enumerate(vs):
            if v is not None:
                reach[a, j], blocked[a, j] = True, state_from_parts(v)
    nbrs = np.array([state_from_parts(neighbours[a]) for a in range(n)], dtype=np.int64)
    return ValidityTable(reach, blocked, nbrs, np.array(first, dtype=bool))


@pytest.fixture(scope="module")
def checker():
    return PlacementChecker()


@pytest.fixture(scope="module")
def env():
    e = gym.make("AssemblySeq-v0", max_parts=7)
    yield e
    e.close()


# ---------------------------------------------------------------------------- checks shared by every case
def check_against_table(why, table: ValidityTable) -> None:
    """Every claim of an explanation, checked against the validity table and brute force."""
    n = table.num_parts
    complete, longest = experts.brute_force_replay(table)
    assert why.feasible == bool(complete) == experts.solve_table(table).feasible
    target = why.placed_state
    if why.feasible:
        assert table.is_valid_sequence(why.placed_order)
    s = 0
    for a in why.placed_order:  # the order is valid step by step and places exactly the largest set
        assert table.is_valid(s, a)
        s |= 1 << a
    assert s == target and len(why.placed_order) == longest
    assert [u.part for u in why.unreachable] == [a for a in range(n) if not table.reachable[a].any()]
    if why.feasible:
        assert why.kind is None and why.left_over == () and why.num_sequences > 0
        return
    assert table.valid_actions(target) == 0  # maximal: nothing can follow it
    assert [lo.part for lo in why.left_over] == [a for a in range(n) if not (target >> a) & 1]
    if why.unreachable:
        assert why.kind == InfeasibilityKind.UNREACHABLE_PART
    elif table.valid_actions(0) == 0:
        assert why.kind == InfeasibilityKind.NO_VALID_FIRST_PART and why.placed_order == ()
    else:
        assert why.kind == InfeasibilityKind.ORDERING_CONFLICT
    # ties: the smallest bitmask among the reachable states of the largest size
    sol = experts.solve_table(table)
    largest = [x for x in sol.reachable_states() if x.bit_count() == len(why.placed_order)]
    assert target == min(largest) and why.num_largest_sets == len(largest)
    for lo in why.left_over:
        a = lo.part
        assert lo.reason == table.reason(target, a)[0]
        reach = [k for k in range(table.reachable.shape[1]) if table.reachable[a, k]]
        hits = [int(table.blocked_by[a, k]) & target for k in reach]
        assert [set(b) for _, b in lo.variant_blockers] == [set(parts_from_state(h)) for h in hits]
        assert set(lo.blocking_parts) == set(parts_from_state(functools.reduce(operator.or_, hits, 0)))
        if lo.reason == FailureReason.UNREACHABLE:
            assert not reach and "no grasp reaches it" in lo.text
        elif lo.reason == FailureReason.UNSUPPORTED:
            if target == 0:
                assert not table.first_allowed[a] and "cannot be placed first" in lo.text
            else:
                assert not int(table.neighbours[a]) & target and lo.text.endswith("touches no placed part")
        else:
            assert lo.reason == FailureReason.BLOCKED and all(hits) and lo.blocking_parts
            assert lo.supported and "every reachable grasp collides with part" in lo.text
    d = json.loads(json.dumps(why.to_dict()))
    assert d["feasible"] is False and d["kind"] == why.kind.value and d["text"] == why.text
    assert d["largest_placeable"]["order"] == list(why.placed_order)


def replay(env, why) -> None:
    """Place the largest placeable set in its order through the env: every step valid; the last one
    completes the assembly (feasible) or leaves a dead end (the set is maximal)."""
    _, info = env.reset(options={"assembly": why.assembly})
    if not why.placed_order:
        assert not info["action_mask"].any()
        return
    for i, a in enumerate(why.placed_order):
        assert info["action_mask"][a] == 1
        _, _, term, _, info = env.step(a)
        assert term == (i == len(why.placed_order) - 1)
    assert info["placed"] == why.placed_order
    if why.feasible:
        assert info["is_success"]
    else:
        assert info["failure"] == "dead_end"
        assert info["failure_detail"] == {"remaining": [lo.part for lo in why.left_over]}


# ---------------------------------------------------------------------------- known answers (MuJoCo)
def test_infeasibility_kinds_of_dataset_records(checker):
    from experts.records import Record, record_to_json

    cases = [(t_joint_with_bracket(), "feasible"), (line_of_four(), "unreachable_part"),
             (stack_of_three(), "ordering_conflict")]
    records = []
    for i, (a, _) in enumerate(cases):
        table = checker.table(a)
        records.append(Record(record_to_json(i, a, table, experts.solve_table(table)), f"case:{i}"))
    kinds = experts.infeasibility_kinds(records)
    assert isinstance(kinds, np.ndarray) and kinds.tolist() == [kind for _, kind in cases]


def test_unreachable_parts_with_their_radii(checker, env):
    a = line_of_four()
    table = checker.table(a)
    why = explain_infeasible(a, table=table)
    assert why.kind == InfeasibilityKind.UNREACHABLE_PART and not why.feasible
    assert [(u.part, round(u.radius_m, 3)) for u in why.unreachable] == [(2, 0.86), (3, 1.04)]
    assert why.placed_order == (0, 1)
    assert [lo.reason for lo in why.left_over] == [FailureReason.UNREACHABLE] * 2
    assert why.text == ("infeasible, unreachable parts 2, 3: at most 2 of 4 parts can be placed (order 0, 1); "
                        "part 2: no grasp reaches it (0.860 m from the robot base); "
                        "part 3: no grasp reaches it (1.040 m from the robot base)")
    check_against_table(why, table)
    replay(env, why)


def test_ordering_conflict_agrees_with_the_direct_mujoco_check(checker, env):
    a = stack_of_three()
    assert a.parts[0].y_mm == 0  # the middle profile is part 0
    table = checker.table(a)
    why = explain_infeasible(a, table=table)
    assert why.kind == InfeasibilityKind.ORDERING_CONFLICT
    assert why.text == ("infeasible, ordering conflict: at most 1 of 3 parts can be placed (order 0); "
                        "part 1: every reachable grasp collides with part 0; "
                        "part 2: every reachable grasp collides with part 0")
    for lo in why.left_over:  # the reason, from a scene holding only the placed parts
        direct = checker.check_direct(a, why.placed, lo.part)
        assert direct.reason == lo.reason and direct.blocking_parts == lo.blocking_parts
    check_against_table(why, table)
    replay(env, why)


def test_no_valid_first_part(checker, env):
    a = Assembly((Part(B, 500, 0, 0), Part(B, 520, 0, 0)))
    why = explain_infeasible(a, robot="iiwa7")  # the table from MuJoCo
    assert why.kind == InfeasibilityKind.NO_VALID_FIRST_PART and why.placed_order == ()
    assert why.text == ("infeasible, no valid first part: none of the 2 parts can be placed; "
                        "part 0: cannot be placed first (only a profile can); "
                        "part 1: cannot be placed first (only a profile can)")
    check_against_table(why, checker.table(a))
    replay(env, why)


def test_feasible_assemblies(checker, env):
    why = explain_infeasible(t_joint_with_bracket(), table=checker.table(t_joint_with_bracket()))
    assert why.feasible and why.kind is None and why.placed_order == (0, 1, 2) and why.num_sequences == 1
    assert why.text == "feasible: 1 complete order of 3 parts, e.g. 0, 1, 2"
    assert why.to_dict()["left_over"] == [] and why.roles() == {}
    why = explain_infeasible(flanked(), table=checker.table(flanked()))
    assert why.feasible and why.num_sequences == 4 and why.placed_order == (0, 1, 2)
    replay(env, why)


# ---------------------------------------------------------------------------- known answers (synthetic)
def test_blocked_and_unsupported_reasons_on_a_synthetic_chain():
    # chain 0 - 1 - 2; only 0 may go first; part 1's two grasps hit part 0 and part 2 respectively,
    # part 2 touches only part 1.
    a = Assembly((Part(L, 500, 0, 0), Part(L, 680, 0, 0), Part(L, 860, 0, 0)))
    table = table_of(3, [[1], [0, 2], [1]], [True, False, False], [[()], [(0,), (0, 2)], [()]])
    why = explain_infeasible(a, table=table)
    assert why.text == ("infeasible, ordering conflict: at most 1 of 3 parts can be placed (order 0); "
                        "part 1: every reachable grasp collides with part 0; part 2: touches no placed part")
    assert why.left_over[0].variant_blockers == (("0", (0,)), ("1", (0,)))
    assert why.roles() == {0: "blocker", 1: "blocked", 2: "unsupported"}
    check_against_table(why, table)


def test_blockers_of_different_grasps_and_ties():
    # all three touch; 0 and 1 may go first and are blocked by 2; part 2's two grasps hit 0 and 1
    # respectively. {0, 1}, {0, 2} and {1, 2} are reachable and nothing follows any of them: three largest
    # sets of size 2, and the smallest bitmask, {0, 1}, is shown.
    a = stack(3)
    table = table_of(3, [[1, 2], [0, 2], [0, 1]], [True, True, False], [[(2,)], [(2,)], [(0,), (1,)]])
    why = explain_infeasible(a, table=table)
    assert why.placed == (0, 1) and why.num_largest_sets == 3
    assert why.left_over[0].text == "part 2: every reachable grasp collides with part 0 or 1"
    check_against_table(why, table)


def test_table_of_another_assembly_is_an_error():
    with pytest.raises(ValueError, match="the validity table has 3 parts, the assembly 2"):
        explain_infeasible(stack(2), table=table_of(3, [[1], [0, 2], [1]], [True] * 3, [[()]] * 3))


# ---------------------------------------------------------------------------- properties
def test_generated_assemblies_agree_with_the_expert_and_replay(checker, env):
    rng = np.random.default_rng(2024)
    gen = AssemblyGenerator(min_parts=3, max_parts=6)
    kinds = []
    for _ in range(40):
        a = gen.sample(rng)
        table = checker.table(a)
        why = explain_infeasible(a, table=table)
        assert why.feasible == experts.solve(a, checker=checker).feasible
        check_against_table(why, table)
        replay(env, why)
        assert "\n" not in why.text
        kinds.append(why.kind)
    assert 5 <= sum(k is not None for k in kinds) <= 35, kinds  # a natural mix of both


@st.composite
def random_tables(draw):
    n = draw(st.integers(2, 6))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    edges = draw(st.lists(st.sampled_from(pairs), unique=True)) if pairs else []
    nbrs = [[j for i2, j in edges if i2 == i] + [i2 for i2, j in edges if j == i] for i in range(n)]
    first = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    others = st.lists(st.integers(0, n - 1), max_size=2)
    variant = st.one_of(st.none(), others.map(tuple))
    variants = draw(st.lists(st.lists(variant, min_size=1, max_size=3), min_size=n, max_size=n))
    return n, table_of(n, nbrs, first, variants)


@settings(max_examples=150, deadline=None)
@given(random_tables())
def test_random_tables_agree_with_brute_force(case):
    n, table = case
    check_against_table(explain_infeasible(stack(n), table=table), table)


# ---------------------------------------------------------------------------- picture and CLI
def test_picture_and_cli(tmp_path, capsys):
    from experts.explain_cli import register

    path = tmp_path / "a.json"
    path.write_text(stack_of_three().to_json())
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    png = tmp_path / "why.png"
    args = parser.parse_args(["explain", str(path), "--out", str(png), "--height", "120", "--width", "160"])
    assert args.func(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("infeasible, ordering conflict: at most 1 of 3") and out[1] == f"wrote {png}"
    from PIL import Image

    with Image.open(png) as im:
        assert im.width == 160 and im.height > 120  # the frame plus the title
    args = parser.parse_args(["explain", str(path), "--json"])
    assert args.func(args) == 0
    assert json.loads(capsys.readouterr().out)["left_over"][0]["blocking_parts"] == [0]
    for bad, msg in (("why.jpg", "must end in .png"), ("why.png/x.png", "is a file, not a directory")):
        args = parser.parse_args(["explain", str(path), "--out", str(tmp_path / bad)])
        with pytest.raises(ValueError, match=msg):
            args.func(args)
    args = parser.parse_args(["explain", str(tmp_path), "--robot", "iiwa7"])
    with pytest.raises(ValueError, match="is a directory"):
        args.func(args)
    args = parser.parse_args(["explain", str(path), "--robot", "nope"])
    with pytest.raises(ValueError, match="unknown robot 'nope'"):
        args.func(args)


def test_reexported():
    assert experts.explain_infeasible is explain_infeasible
    assert {"explain_infeasible", "InfeasibilityExplanation", "InfeasibilityKind"} <= set(experts.__all__)
