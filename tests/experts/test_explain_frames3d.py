"""explain_infeasible on the frames3d level: the kinds unstable / over_hold_budget / holder_blocks with their
culprit parts, on tiny hand-built tables with known answers, and consistency with the relaxations on random
tables and generated assemblies."""

from __future__ import annotations

import numpy as np
import pytest

import experts
from asp_gym.core import FailureReason
from asp_gym.generator3d import FrameGenerator
from experts.explain_frames import diagnose_frames, transparent_holders
from tests._support import frames_tables as ft


@pytest.fixture(scope="module")
def assemblies():
    """Generated assemblies of 2..12 parts: the explanation reads only their part count and positions when a
    table is passed."""
    gen, rng = FrameGenerator(min_parts=2, max_parts=12), np.random.default_rng(0)
    out = {}
    for n in range(2, 13):
        out[n] = gen.generate(n, rng)
    return out


def bridge_with_rider(hold_budget=1):
    """ft.bridge plus a profile 5 lying on the beam 2 (support patch x 50-90 on it), whose one variant is blocked
    by bracket 3 and passes through the holder of the beam: 5 must follow 2 (it rests on it) and precede 3, while
    2 is held. Infeasible for every budget; feasible with transparent holders."""
    touching = [(0, 2), (1, 2), (0, 3), (2, 3), (1, 4), (2, 4), (2, 5)]
    post, beam = 0.35 * 0.12, 0.35 * 0.1
    facts = ft.make_facts(
        [post, post, beam, 0.02, 0.02, beam], [(10, 10), (130, 10), (70, 10), (30, 10), (110, 10), (70, 10)],
        brackets=(3, 4), touching=touching,
        patches={(0, ft.TABLE): (0, 20, 0, 20), (1, ft.TABLE): (120, 140, 0, 20), (3, 2): (20, 40, 0, 20),
                 (4, 2): (100, 120, 0, 20), (5, 2): (50, 90, 0, 20)})
    return ft.make_table(facts, [[True]] * 6, [[0], [0], [0b11000], [0], [0], [0b1000]],
                         ft.neighbour_masks(6, touching), [True, True, False, False, False, False],
                         holder_blocked=[[0]] * 5 + [[0b100]], hold_budget=hold_budget)


def double_bridge(hold_budget=1):
    """Two copies of ft.bridge 300 mm apart (parts 0-4 and 5-9); beam 7 is blocked by bracket 3 and beam 2 by
    bracket 8, so one beam is placed while the other is still held: two held at once. Infeasible with budget 1,
    feasible with 2."""
    one = [(0, 2), (1, 2), (0, 3), (2, 3), (1, 4), (2, 4)]
    touching = one + [(i + 5, j + 5) for i, j in one]
    post, beam = 0.35 * 0.12, 0.35 * 0.1
    com = [(10, 10), (130, 10), (70, 10), (30, 10), (110, 10)]
    patches = {(0, ft.TABLE): (0, 20, 0, 20), (1, ft.TABLE): (120, 140, 0, 20), (3, 2): (20, 40, 0, 20),
               (4, 2): (100, 120, 0, 20)}
    patches.update({(i + 5, ft.TABLE if j == ft.TABLE else j + 5): (x0 + 300, x1 + 300, y0, y1)
                    for (i, j), (x0, x1, y0, y1) in patches.items()})
    facts = ft.make_facts([post, post, beam, 0.02, 0.02] * 2, com + [(x + 300, y) for x, y in com],
                          brackets=(3, 4, 8, 9), touching=touching, patches=patches)
    blocked = [[0], [0], [0b11000 | 1 << 8], [0], [0], [0], [0], [0b11000 << 5 | 1 << 3], [0], [0]]
    return ft.make_table(facts, [[True]] * 10, blocked, ft.neighbour_masks(10, touching),
                         [True, True, False, False, False] * 2, hold_budget=hold_budget)


def test_bridge_unstable_with_budget_zero_feasible_with_one(assemblies):
    why = experts.explain_infeasible(assemblies[5], table=ft.bridge().with_hold_budget(0))
    assert not why.feasible and why.kind == experts.InfeasibilityKind.UNSTABLE
    d = why.diagnosis
    # relaxed first order 0, 1, 2, 3, 4: the beam alone is held, then bracket 3 bolts it to post 0 and the
    # cluster {0, 2, 3} is held until bracket 4 bolts it to post 1 as well
    assert d.relaxed_order == (0, 1, 2, 3, 4) and d.needed_hold_budget == 1 and not d.holders_transparent
    assert d.steps == ((2, FailureReason.UNSTABLE, (2,)), (3, FailureReason.UNSTABLE, (0, 2, 3)))
    assert why.culprits == (0, 2, 3)
    assert "unstable: every order needs a part held (parts 0, 2 and 3; feasible with hold budget 1)" in why.text
    assert {lo.reason for lo in why.left_over} <= {FailureReason.UNSTABLE, FailureReason.BLOCKED,
                                                   FailureReason.UNSUPPORTED}
    out = why.to_dict()
    assert out["level"] == "frames3d" and out["hold_budget"] == 0 and out["culprits"] == [0, 2, 3]
    assert out["relaxation"]["needed_hold_budget"] == 1 and out["relaxation"]["rejected_steps"]
    assert experts.explain_infeasible(assemblies[5], table=ft.bridge()).feasible


def test_cantilever_the_finished_frame_does_not_stand(assemblies):
    why = experts.explain_infeasible(assemblies[2], table=ft.cantilever())
    assert why.kind == experts.InfeasibilityKind.UNSTABLE and why.culprits == (1,)
    assert why.diagnosis.relaxed_order == () and why.diagnosis.needed_hold_budget is None
    assert "the finished frame does not stand by itself (part 1 would stay held)" in why.text
    (lo,) = why.left_over
    assert lo.reason == FailureReason.UNSTABLE and lo.culprits == (1,) and lo.last
    assert "the finished frame would not stand" in lo.text


def test_holder_in_the_way(assemblies):
    table = bridge_with_rider()
    why = experts.explain_infeasible(assemblies[6], table=table)
    # the largest placeable set is every part but 5, which bracket 3 then blocks: the picture shows that set;
    # the kind (from the relaxation) names the held beam 2 whose holder is in the way
    assert why.placed == (0, 1, 2, 3, 4) and why.roles() == {3: "blocker", 5: "blocked"}
    assert why.kind == experts.InfeasibilityKind.HOLDER_BLOCKS and why.culprits == (2,)
    assert why.diagnosis.holders_transparent and why.diagnosis.needed_hold_budget is None
    assert [(a, r) for a, r, _ in why.diagnosis.steps] == [(5, FailureReason.HOLDER_BLOCKS)]
    assert experts.solve_table(transparent_holders(table)).feasible
    assert not experts.solve_table(table.with_hold_budget(6)).feasible
    assert "holder blocks" in why.text


def test_over_hold_budget(assemblies):
    why = experts.explain_infeasible(assemblies[10], table=double_bridge())
    assert why.kind == experts.InfeasibilityKind.OVER_HOLD_BUDGET
    # relaxed first order 0, 1, 2, 4, 5, 6, 7, ...: the cluster {1, 2, 4} (beam 2 bolted to post 1) is still
    # held when beam 7 goes in, held too
    assert why.diagnosis.needed_hold_budget == 2 and why.culprits == (1, 2, 4, 7)
    assert why.diagnosis.steps == ((7, FailureReason.OVER_HOLD_BUDGET, (1, 2, 4, 7)),)
    assert "over hold budget: every order needs more than 1 held at once" in why.text
    assert experts.solve_table(double_bridge(2)).feasible


def test_relaxations_are_consistent_on_random_tables():
    rng = np.random.default_rng(11)
    kinds = set()
    for _ in range(400):
        n = int(rng.integers(2, 7))
        table = ft.random_table(rng, n, hold_budget=int(rng.integers(0, 2)))
        if experts.solve_table(table).feasible or not table.reachable.any(axis=1).all() or not table.valid_actions(0):
            continue
        d = diagnose_frames(table)
        kinds.add(d.kind)
        if d.relaxed_order:
            relaxed = transparent_holders(table) if d.holders_transparent else table
            if d.needed_hold_budget is not None:
                relaxed = relaxed.with_hold_budget(d.needed_hold_budget)
                assert not experts.solve_table(relaxed.with_hold_budget(d.needed_hold_budget - 1)).feasible
            assert relaxed.is_valid_sequence(d.relaxed_order)
            assert d.steps and set(d.culprits) == {c for _, _, cs in d.steps for c in cs}
        elif d.kind == "unstable":
            assert table.stability.num_held(table.full_state) > 0
        else:
            assert d.kind == "ordering_conflict"
            assert not experts.solve_table(transparent_holders(table).with_hold_budget(n)).feasible
    assert kinds >= {"unstable", "ordering_conflict", "over_hold_budget"}


def test_generated_assembly_explained_from_mujoco(tmp_path):
    gen, rng = FrameGenerator(min_parts=3, max_parts=5, kind_weights=(0, 0, 1, 0, 0)), np.random.default_rng(2)
    a = gen.generate(4, rng)  # an offset cantilever never stands by itself
    why = experts.explain_infeasible(a)
    assert not why.feasible and why.level == "frames3d" and why.hold_budget == 1
    assert why.to_dict()["assembly"]["level"] == "frames3d"
    frame = why.render(height=120, width=160)
    assert frame.shape == (120, 160, 3) and frame.std() > 0
    png = why.save_png(tmp_path / "why.png", height=120, width=160)
    with open(png, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="a flat validity table for a frames3d assembly"):
        from asp_gym.core import ValidityTable

        experts.explain_infeasible(a, table=ValidityTable(np.ones((4, 1), bool), np.zeros((4, 1), np.int64),
                                                          np.zeros(4, np.int64), np.ones(4, bool)))


def test_roles_mark_the_holders_in_the_way(assemblies):
    rng = np.random.default_rng(4)
    seen = 0
    for _ in range(300):
        n = int(rng.integers(2, 7))
        table = ft.random_table(rng, n)
        why = experts.explain_infeasible(assemblies[n], table=table)
        roles = why.roles()
        assert set(roles.values()) <= set(experts.explain.HIGHLIGHT_ROLES)
        for lo in why.left_over:
            assert roles[lo.part] == lo.reason.value
            if lo.reason == FailureReason.HOLDER_BLOCKS:
                seen += 1
                assert lo.culprits and all(roles[c] == "blocker" and (why.placed_state >> c) & 1 for c in lo.culprits)
                assert lo.text.startswith(f"part {lo.part}: the holder of part")
    assert seen


def test_cli_explains_a_3d_assembly_file(tmp_path, capsys):
    import argparse
    import json

    from experts.explain_cli import register

    gen = FrameGenerator(min_parts=3, max_parts=5, kind_weights=(1, 0, 0, 0, 0))
    a = gen.generate(3, np.random.default_rng(0))  # a portal
    path = tmp_path / "frame.json"
    path.write_text(a.to_json())
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command"))
    for budget in ("0", "1"):
        args = parser.parse_args(["explain", str(path), "--json", "--hold-budget", budget])
        assert args.func(args) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["level"] == "frames3d" and out["hold_budget"] == int(budget)
        assert out["feasible"] == experts.solve(a, hold_budget=int(budget)).feasible
    flat = tmp_path / "flat.json"
    from asp_gym.assembly import Assembly, Part
    from asp_gym.parts import PartType

    flat.write_text(Assembly((Part(PartType.LONG_PROFILE, 500.0, 0.0, 0.0),)).to_json())
    args = parser.parse_args(["explain", str(flat), "--hold-budget", "0"])
    with pytest.raises(ValueError, match="--hold-budget: .* is a flat assembly"):
        args.func(args)
