"""Hand-built assemblies with known answers and env replay helpers, shared by several test modules."""

import itertools

from asp_gym import Assembly, Part, PartType

S, L, B = PartType.SHORT_PROFILE, PartType.LONG_PROFILE, PartType.ANGLE_BRACKET


def flanked() -> Assembly:
    """A long profile (the middle, x in [470, 650]) flanked by two flush parallel long profiles, one on
    each long side and each shifted 80 mm along x (top: x in [550, 730]; bottom: x in [390, 570]).

    Grasps of the middle (pads at x = 500, 560, 620 on both sides) each hit at least one neighbour
    once both are placed, but the one at 500 is free of the top neighbour and the one at 620 of the
    bottom one. The neighbours' outer grasps clear the middle. Numbered from the origin:
    0 = bottom (480, -20), 1 = middle (560, 0), 2 = top (640, 20). Valid orders, by hand: the middle is
    never last, and every later part must touch a placed one:
    (1, 0, 2), (1, 2, 0), (0, 1, 2), (2, 1, 0).
    """
    return Assembly((Part(L, 560, 0, 0), Part(L, 640, 20, 0), Part(L, 480, -20, 0)))


def t_joint_with_bracket() -> Assembly:
    """A long profile along y, a short profile butting against it along x, a bracket in the corner."""
    return Assembly((
        Part(L, 500, 0, 90),          # x in [490, 510], y in [-90, 90]
        Part(S, 540, 0, 0),           # x in [510, 570], y in [-10, 10]
        Part(B, 520, 20, 0),          # x in [510, 530], y in [10, 30]: touches both
    ))


def replay(env, assembly, order):
    """Place ``order`` one part at a time from a fresh reset; returns the last info."""
    _, info = env.reset(options={"assembly": assembly})
    for a in order:
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    return info


def successful_orders(env, assembly):
    """Every order of ``assembly``'s parts that the env reports as a success (brute force over N!)."""
    n = assembly.num_parts
    return {order for order in itertools.permutations(range(n)) if replay(env, assembly, order)["is_success"]}
