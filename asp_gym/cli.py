"""Subcommands of the ``asp-gym`` command that need only asp_gym: ``sample``, ``check``, ``render`` and
``env-demo``; and :func:`run`, the error handling every ``asp-gym`` entry point shares. The top-level
command (``agents.cli:main``) gathers these with the experts' and agents' subcommands.

Errors: a subcommand raises; :func:`run` prints one line ``asp-gym COMMAND: error: MESSAGE`` on stderr
and returns the exit status of the error's class (:func:`asp_gym.errors.exit_code_for`: 2 a bad argument,
3 a bad input file, 4 a dataset, 5 a checkpoint, 6 an output path, 7 a busy dataset, 8 no rendering,
10 another OS error, 1 a bug). A usage error is one line ``PROG: error: MESSAGE (see 'PROG --help')`` (exit
status 2). Ctrl-C prints one line and exits 130. ``--debug`` (before or after the subcommand) shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import sys
import types
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from asp_gym.cli_args import float_in, int_at_least
from asp_gym.errors import EXIT_INTERNAL, AspGymError, Interrupted, exit_code_for

__all__ = ["register", "env_demo", "main", "run", "add_debug_flag", "one_line_usage_errors", "error_line"]


def _load_assembly(path: str):
    from asp_gym.assembly import Assembly

    return Assembly.from_file(path)


# --------------------------------------------------------------------------------------- error handling
def add_debug_flag(parser: argparse.ArgumentParser) -> None:
    """Add ``--debug`` to ``parser`` and to every subcommand parser under it (those registered later
    by other layers included, when called after they are), so it works before or after the subcommand."""

    def walk(p: argparse.ArgumentParser, top: bool) -> None:
        if not any("--debug" in a.option_strings for a in p._actions):
            p.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                           help="on an error, show the full traceback instead of one line")
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in dict.fromkeys(action.choices.values()):
                    walk(child, False)

    walk(parser, True)


def _usage_error(parser: argparse.ArgumentParser, message: str):
    """``ArgumentParser.error`` without the usage block: one line, and where to read the usage."""
    parser.exit(2, f"{parser.prog}: error: {' '.join(message.split())} (see '{parser.prog} --help')\n")


def one_line_usage_errors(parser: argparse.ArgumentParser) -> None:
    """Make a usage error of ``parser`` and of every subcommand parser under it one line
    ``PROG: error: MESSAGE (see 'PROG --help')`` (exit status 2) instead of argparse's usage block."""

    def walk(p: argparse.ArgumentParser) -> None:
        p.error = types.MethodType(_usage_error, p)  # type: ignore[method-assign]
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in dict.fromkeys(action.choices.values()):
                    walk(child)

    walk(parser)


def _chosen_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost subcommand parser that ``args`` went through (``parser`` itself without one)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            child = action.choices.get(getattr(args, action.dest, None) or "")
            if child is not None:
                return _chosen_parser(child, args)
    return parser


def error_line(exc: BaseException) -> str:
    """The one-line description of ``exc`` that :func:`run` prints after ``asp-gym COMMAND: ``."""
    if isinstance(exc, OSError) and not isinstance(exc, AspGymError) and exc.filename is not None:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    if isinstance(exc, Interrupted):
        return f"interrupted: {text}"
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted (Ctrl-C)"
    if exit_code_for(exc) == EXIT_INTERNAL:
        return (f"internal error: {type(exc).__name__}: {text} (this is a bug; rerun with --debug for the "
                "traceback and report it)")
    return f"error: {text}"


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None,
        stderr=None) -> int:
    """Parse ``argv`` with ``parser`` and run the chosen subcommand's ``func(args)``.

    Any exception becomes one line on ``stderr`` and the exit status of its class (see the module
    docstring); warnings are shown as one ``asp-gym COMMAND: warning: ...`` line each. With ``--debug``
    the exception propagates (a traceback). A usage error is one line with a hint at ``--help`` (exit
    status 2, :func:`one_line_usage_errors`).

    :returns: the exit status (0 on success).
    """
    add_debug_flag(parser)
    one_line_usage_errors(parser)
    err = sys.stderr if stderr is None else stderr
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # named by the subcommand that was given them, not by the top-level parser
            _chosen_parser(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
    except KeyboardInterrupt as exc:
        print(f"{parser.prog}: {error_line(exc)}", file=err)
        return exit_code_for(exc)
    func: Callable | None = getattr(args, "func", None)
    command = getattr(args, "command", None)
    if func is None:
        parser.print_help()
        return 0 if command is None else 2
    prog = f"{parser.prog} {command}" if command else parser.prog

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        print(f"{prog}: warning: {' '.join(str(message).split())}", file=err)

    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            return int(func(args) or 0)
        except (Exception, KeyboardInterrupt) as exc:
            if getattr(args, "debug", False):
                raise
            print(f"{prog}: {error_line(exc)}", file=err)
            return exit_code_for(exc)


def cmd_sample(args: argparse.Namespace) -> int:
    from asp_gym.generator import AssemblyGenerator
    from asp_gym.sim.robot import get_robot

    get_robot(args.robot)  # an unknown name is an error even in the natural mode, which does not use it

    gen = AssemblyGenerator(min_parts=args.min_parts, max_parts=args.max_parts, mode=args.mode, robot=args.robot)
    rng = np.random.default_rng(args.seed)
    for _ in range(args.num):
        print(gen.sample(rng).to_json())
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from asp_gym.sim.checker import PlacementChecker
    from asp_gym.text_view import plan_view

    a = _load_assembly(args.assembly)
    table = PlacementChecker(args.robot).table(a)
    print(plan_view(a))
    print("valid first placements:", list(table.valid_action_list(0)))
    for i in range(a.num_parts):
        reach = [n for n, ok in zip(table.variant_names[i], table.reachable[i], strict=False) if ok]
        blocked = {
            n: [j for j in range(a.num_parts) if (int(table.blocked_by[i, k]) >> j) & 1]
            for k, n in enumerate(table.variant_names[i]) if table.reachable[i, k]
        }
        print(f"part {i}: reachable grasps {reach}; blocked by {blocked}")
    return 0


def _parse_sequence(text: str) -> tuple[int, ...]:
    try:
        seq = tuple(int(tok) for tok in text.split(","))
    except ValueError:
        raise ValueError(f"--sequence must be comma-separated part indices such as 1,0,2; got {text!r}") from None
    return seq


def _or(value, default):
    return default if value is None else value


def cmd_render(args: argparse.Namespace) -> int:
    from asp_gym.errors import OutputPathError
    from asp_gym.files import check_output_file

    suffix = Path(args.out).suffix.lower()
    if suffix not in (".png", ".gif"):
        raise OutputPathError(f"--out {args.out!r} must end in .png (a still image) or .gif (an animation)")
    out = check_output_file(args.out, "image" if suffix == ".png" else "animation", suffixes=(suffix,),
                            inputs=[args.assembly])
    if suffix == ".gif":
        return _render_gif(args, out)
    if args.sequence is not None:
        raise ValueError("--sequence animates a plan: give --out a .gif path (a .png is a still image)")
    from asp_gym.sim.render import SceneRenderer, require_offscreen_gl, save_png

    require_offscreen_gl()
    r = SceneRenderer(args.robot, height=_or(args.height, 480), width=_or(args.width, 640))
    a = _load_assembly(args.assembly)
    try:
        frame = r.render(a, state=(1 << a.num_parts) - 1 if args.placed else 0)
    finally:
        r.close()
    save_png(out, frame)
    print(f"wrote {out}")
    return 0


def _render_gif(args: argparse.Namespace, out: Path) -> int:
    from PIL import Image

    from asp_gym.sim.animation import render_sequence_gif
    from asp_gym.sim.checker import PlacementChecker
    from asp_gym.sim.gif_writer import check_frames
    from asp_gym.sim.render import require_offscreen_gl

    if args.placed:
        raise ValueError("--placed draws a still image: drop it, or give --out a .png path")
    width, height = _or(args.width, 480), _or(args.height, 360)
    check_frames(width, height, args.frames_per_part)
    if not 0.0 < args.fps <= 50.0:
        raise ValueError(f"--fps {args.fps}: must be in (0, 50]")
    require_offscreen_gl()
    a = _load_assembly(args.assembly)
    seq = _parse_sequence(args.sequence) if args.sequence is not None else None
    if getattr(a, "level", "flat") == "frames3d":  # a 3D frame: its checker's table and motions
        from asp_gym.sim.checker3d import FramesChecker

        checker = FramesChecker(args.robot)
    else:
        checker = PlacementChecker(args.robot)
    table = checker.table(a)
    if seq is None:
        seq = table.first_valid_order()
        if seq is None:
            raise ValueError(f"{args.assembly}: no complete valid placement order exists for robot "
                             f"{checker.robot.name!r} (every order reaches a dead end); pass --sequence to "
                             "animate a valid partial one")
    path = render_sequence_gif(a, seq, out, robot=checker.robot, width=width, height=height,
                               frames_per_part=args.frames_per_part, fps=args.fps, table=table)
    with Image.open(path) as im:
        frames = im.n_frames
    size = path.stat().st_size
    print(f"wrote {path} (order {','.join(map(str, seq))}; {frames} frames, {size / 1024:.0f} KiB)")
    return 0


def env_demo(out_dir: str | Path = "runs/demo", episodes: int = 20, seed: int = 0, robot=None,
             stream=sys.stdout) -> dict:
    """Sample assemblies, print them, run the masked random policy in ``AssemblySeq-v0`` and write a PNG
    of the scene of the first episode's final state. Returns the summary."""
    import gymnasium as gym

    import asp_gym  # noqa: F401  (registers the env)
    from asp_gym.files import check_output_dir, check_output_file
    from asp_gym.sim.render import require_offscreen_gl, save_png
    from asp_gym.text_view import plan_view

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r}: must be an integer >= 1")
    out = check_output_dir(out_dir, "demo output directory")
    check_output_file(out / "scene.png", "image")
    require_offscreen_gl()
    env = gym.make("AssemblySeq-v0", render_mode="rgb_array", robot=robot)
    rng = np.random.default_rng(seed)
    successes, failures, first_frame = 0, {}, None
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        a = env.unwrapped.assembly
        if ep < 3:
            print(f"episode {ep}: {a.num_parts}-part assembly\n{plan_view(a)}", file=stream)
        done = False
        while not done:
            mask = info["action_mask"]
            action = int(rng.choice(np.flatnonzero(mask))) if mask.any() else 0
            obs, reward, term, trunc, info = env.step(action)
            done = term or trunc
        if info["is_success"]:
            successes += 1
        else:
            failures[info["failure"]] = failures.get(info["failure"], 0) + 1
        if ep < 3:
            print(f"  order {list(info['placed'])} -> {'success' if info['is_success'] else info['failure']}",
                  file=stream)
        if first_frame is None:
            first_frame = env.render()
    png = out / "scene.png"
    save_png(png, first_frame)
    env.close()
    summary = {"episodes": episodes, "successes": successes, "failures": failures, "png": str(png)}
    print(f"masked-random policy: {successes}/{episodes} episodes succeeded; failures {failures}", file=stream)
    print(f"rendered the first episode's final state to {png}", file=stream)
    return summary


def cmd_env_demo(args: argparse.Namespace) -> int:
    env_demo(args.out, args.episodes, args.seed, args.robot)
    return 0


def register(subparsers) -> None:
    """Add this layer's subcommands to an argparse ``subparsers`` object."""
    p = subparsers.add_parser("sample", help="print random assemblies as JSON lines")
    p.add_argument("--num", type=int_at_least(0), default=5)
    p.add_argument("--min-parts", type=int, default=3)
    p.add_argument("--max-parts", type=int, default=7)
    p.add_argument("--mode", choices=["natural", "feasible"], default="natural")
    p.add_argument("--robot", default=None)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_sample)

    p = subparsers.add_parser("check", help="run the robot checks on an assembly JSON file")
    p.add_argument("assembly")
    p.add_argument("--robot", default=None)
    p.set_defaults(func=cmd_check)

    p = subparsers.add_parser(
        "render", help="render an assembly JSON file to a PNG, or animate a placement order to a GIF (MUJOCO_GL=egl)",
        description="A .png --out is a still image of the assembly; a .gif --out animates the arm placing the parts "
                    "in the --sequence order (default: the first complete valid order found by depth-first search).")
    p.add_argument("assembly")
    p.add_argument("--out", default="assembly.png", help="output .png (still) or .gif (animation)")
    p.add_argument("--placed", action="store_true", help="PNG: draw all parts placed (default: all ghosts)")
    p.add_argument("--sequence", default=None, metavar="I,J,...",
                   help="GIF: placement order as comma-separated part indices, e.g. 1,0,2")
    p.add_argument("--robot", default=None)
    p.add_argument("--height", type=int, default=None, help="frame height [px] (default 480 PNG, 360 GIF)")
    p.add_argument("--width", type=int, default=None, help="frame width [px] (default 640 PNG, 480 GIF)")
    p.add_argument("--frames-per-part", type=int, default=12, help="GIF: frames per placed part (default 12)")
    p.add_argument("--fps", type=float_in(0.01, 50.0), default=8.0, help="GIF: frames per second (default 8)")
    p.set_defaults(func=cmd_render)

    p = subparsers.add_parser("env-demo", help="masked-random episodes in AssemblySeq-v0 + a rendered PNG")
    p.add_argument("--out", default="runs/demo")
    p.add_argument("--episodes", type=int_at_least(1), default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot", default=None)
    p.set_defaults(func=cmd_env_demo)


def main(argv: list[str] | None = None) -> int:
    """Run only this layer's subcommands (the full command is ``agents.cli:main``); returns the exit
    status (errors as one line, see :func:`run`)."""
    parser = argparse.ArgumentParser(prog="asp-gym")
    register(parser.add_subparsers(dest="command", required=True))
    return run(parser, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
