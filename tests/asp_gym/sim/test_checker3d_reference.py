"""The 3D level's MuJoCo facts stay what they were: the facts of generated frames (3-9 parts, both robots) against
digests stored from the checker as it was before the fast transit path (commit 2670a95: every transit sample
collided with every obstacle). A failing digest means a fact changed: ``reachable``, ``blocked_by``,
``holder_blocked``, ``neighbours``, ``grounded`` or the grasp names of some frame."""

import hashlib

import numpy as np
import pytest

from asp_gym.generator3d import FrameGenerator
from asp_gym.sim.checker3d import FramesChecker

REFERENCE = {
    "iiwa14": (
        "dc2b5f71d8152a3c", "d8daeb56d5ae176b", "bae8a0e98e2e8338", "d5b1ab6307aa3d49", "98731f384695e015",
        "6804869ffcc96741", "f8db565d59e0622a", "ccd9285c820639e7", "18d0e214cd2e630c", "22d2c082ec243abc",
        "6889f40b146bdb4e", "0e1f42a245a7d36e", "15cda42f21bf4256", "7f911443e673c376", "00a6b8ac169b9db6",
        "46460fbebe373360", "ee0402af046a5b85", "0e3e53761ae4c87e", "ff05ce0c9440b8d1", "5640f9dbfac1220b",
        "14a921282088e543", "7ae5356a5793f626", "f81dd35617888179", "6b79a8e51515cf81", "33c4ed364b5fc9b0",
        "fbdc8f599973816f", "90d60a3b9534e4eb", "5714131d737c0cc1", "a9037073a562dfd1", "9e0491d287491415",
        "ecff9b5fca84f427", "678f6f707bd11e39", "c8133b20cc49c8cf", "b23be81324e80502", "b309f7d4da8c4750",
        "b96841341e7cbdcf", "a1fdda1f14f751aa", "00a5aad47a778aff", "e030a74857726020", "5ef97527c4ee75ee",
    ),
    "iiwa7": (
        "a3de2010a2fa66de", "d8daeb56d5ae176b", "bae8a0e98e2e8338", "d5b1ab6307aa3d49", "0f123a5fb75a51e5",
        "6804869ffcc96741", "b703f61e7c61a5a1", "77c1ba575cc101a7", "a7e9fc79dfb490de", "0b52b6f3b2741a3f",
        "636734c39d6aae5c", "cfe74958b8edede7", "4ff0bcb2f493062c", "f91c4561593cccd5", "00a6b8ac169b9db6",
        "ae7d73837b7905a6", "536d0f6abcba46cb", "00bd7a2727ff3426", "ff05ce0c9440b8d1", "66d709e7d85a2a52",
    ),
}
"""Per robot, the digest of frame ``i`` (``FrameGenerator(min_parts=3, max_parts=9)``, seed ``[2026, i]``)."""


def facts_digest(facts) -> str:
    """sha256 (16 hex digits) over the facts' arrays (dtype, shape, bytes) and grasp names."""
    h = hashlib.sha256()
    for arr in (facts.reachable, facts.blocked_by, facts.holder_blocked, facts.neighbours, facts.grounded):
        a = np.ascontiguousarray(arr)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    h.update(repr(facts.variant_names).encode())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("robot", sorted(REFERENCE))
def test_facts_of_generated_frames_equal_the_stored_reference(robot):
    checker = FramesChecker(robot)
    gen = FrameGenerator(min_parts=3, max_parts=9)
    sizes, got = set(), []
    for i in range(len(REFERENCE[robot])):
        a = gen.sample(np.random.default_rng([2026, i]))
        sizes.add(a.num_parts)
        got.append(facts_digest(checker.facts(a)))
    changed = [i for i, (g, r) in enumerate(zip(got, REFERENCE[robot], strict=True)) if g != r]
    assert not changed, f"{robot}: the facts of frames {changed} changed"
    assert min(sizes) == 3 and max(sizes) >= 8


def test_a_checker_reused_across_frames_gives_the_facts_of_a_fresh_one():
    gen = FrameGenerator(min_parts=5, max_parts=7)
    frames = [gen.sample(np.random.default_rng([2026, 100 + i])) for i in range(3)]
    reused = FramesChecker("iiwa7")
    first = [facts_digest(reused.facts(a)) for a in frames]
    again = [facts_digest(reused.facts(a)) for a in reversed(frames)][::-1]
    fresh = [facts_digest(FramesChecker("iiwa7").facts(a)) for a in frames]
    assert first == again == fresh
