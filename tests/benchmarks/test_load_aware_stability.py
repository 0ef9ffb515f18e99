"""The load-aware diagnostic of benchmarks/stability_settle.py on two tiny frames with known answers, each
checked against the settle test too: a part on a stable beam's overhang tips the beam (the rule misses it),
and a part on a held beam's other end is a counterweight (the rule holds a beam that stands)."""

from __future__ import annotations

from asp_gym.assembly3d import Assembly3D, Part3D
from asp_gym.parts import PartType
from asp_gym.sim.settle import settle_test
from asp_gym.stability import stability_facts
from benchmarks._load_aware_stability import load_aware_held


def _index(asm: Assembly3D, part: Part3D) -> int:
    return asm.parts.index(part)


POST = Part3D(PartType.POST, 500, 0, 50, (0, 1, 0))  # x 490-510, z 0-100


def test_a_part_on_the_overhang_of_a_stable_beam_makes_it_held():
    beam = Part3D(PartType.MEDIUM_PROFILE, 500, 0, 110)  # x 440-560, centred on the post
    top = Part3D(PartType.SHORT_PROFILE, 550, 0, 130, (0, 0, 1))  # crosswise on the beam's +x end
    asm = Assembly3D([POST, beam, top])
    b, full = _index(asm, beam), 0b111
    facts = stability_facts(asm)
    assert facts.held_parts(full) == 0  # each cluster's own centre of mass is over its support
    assert load_aware_held(facts, full) == 1 << b  # beam + load: (0.042 * 500 + 0.021 * 550) / 0.063 = 516.7
    assert settle_test(asm, full).moved >> b & 1  # and it falls


def test_a_part_on_the_other_end_of_a_held_beam_is_a_counterweight():
    beam = Part3D(PartType.MEDIUM_PROFILE, 540, 0, 110)  # x 480-600: its centre of mass beyond the post
    weight = Part3D(PartType.LONG_PROFILE, 485, 0, 130, (0, 0, 1))  # crosswise over the beam's -x end
    asm = Assembly3D([POST, beam, weight])
    b, full = _index(asm, beam), 0b111
    facts = stability_facts(asm)
    assert facts.held_parts(full) == 1 << b
    assert load_aware_held(facts, full) == 0  # (0.042 * 540 + 0.063 * 485) / 0.105 = 507 inside 490-510
    assert settle_test(asm, full).moved == 0  # released, the beam stands
    assert settle_test(asm, full ^ (1 << _index(asm, weight))).moved >> b & 1  # without the weight it falls
