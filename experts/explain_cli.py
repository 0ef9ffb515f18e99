"""``asp-gym explain``: why an assembly is infeasible, from the exact checker.

The top-level ``asp-gym`` command adds it with :func:`register`::

    asp-gym explain assembly.json                      # one line: feasible, or the kind and the reasons
    asp-gym explain assembly.json --out why.png        # + the picture, culprit parts highlighted
    asp-gym explain assembly.json --json               # the explanation as JSON
    asp-gym explain frame.json --hold-budget 0         # a 3D assembly (schema version 2), nothing held

See :func:`experts.explain.explain_infeasible`.
"""

from __future__ import annotations

import argparse
import json

from asp_gym.cli_args import int_at_least

__all__ = ["register"]


def _explain(args: argparse.Namespace) -> int:
    from asp_gym.assembly import Assembly
    from asp_gym.sim.robot import get_robot
    from experts.explain import explain_infeasible

    robot = get_robot(args.robot)  # check the arguments and the output path before any work
    out = None
    if args.out is not None:
        from asp_gym.sim.highlight import check_frame_size, check_png_path

        out = check_png_path(args.out, inputs=[args.assembly])
        check_frame_size(args.height, args.width)
    assembly = Assembly.from_file(args.assembly)  # the message names the file
    if args.hold_budget is not None and assembly.level == "flat":
        raise ValueError(f"--hold-budget: {args.assembly} is a flat assembly, which holds nothing; drop the flag")
    budget = 1 if args.hold_budget is None else args.hold_budget
    why = explain_infeasible(assembly, robot=robot, hold_budget=budget)
    print(json.dumps(why.to_dict(), indent=2) if args.json else why.text)
    if out is not None:
        why.save_png(out, height=args.height, width=args.width)
        print(f"wrote {out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``explain`` subcommand (sets ``func``)."""
    p = subparsers.add_parser(
        "explain", help="why an assembly is infeasible (exact checker), optionally as a picture",
        description="Explain an assembly with the exact checker: feasible, or the kind of infeasibility "
                    "(unreachable part, no valid first part, ordering conflict; on the 3D level also unstable, "
                    "over hold budget, holder blocks), the largest set of parts that "
                    "can be placed with an order, and why each part left over cannot follow. --out writes a "
                    "picture with the culprit parts highlighted (needs MUJOCO_GL=egl).")
    p.add_argument("assembly", help="assembly JSON file")
    p.add_argument("--out", default=None, metavar="PNG", help="also write the picture to this .png file")
    p.add_argument("--robot", default=None, help="robot name (default: iiwa7)")
    p.add_argument("--json", action="store_true", help="print the explanation as JSON")
    p.add_argument("--hold-budget", type=int_at_least(0), default=None, metavar="B",
                   help="3D assemblies: how many clusters may be held at a time (default: 1)")
    p.add_argument("--height", type=int, default=480, help="picture height [px] (default: %(default)s)")
    p.add_argument("--width", type=int, default=640, help="picture width [px] (default: %(default)s)")
    p.set_defaults(func=_explain)
