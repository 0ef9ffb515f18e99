"""Subcommands of the ``asp-gym`` command that need only asp_gym: ``sample``, ``check``, ``render`` and
``env-demo``. The top-level command (``agents.cli:main``) gathers these with the experts' and agents'."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

__all__ = ["register", "env_demo", "main"]


def _load_assembly(path: str):
    from asp_gym.assembly import Assembly

    if Path(path).is_dir():
        raise ValueError(f"{path} is a directory, not an assembly JSON file")
    return Assembly.from_json(Path(path).read_text())


def cmd_sample(args: argparse.Namespace) -> int:
    from asp_gym.generator import AssemblyGenerator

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


def _first_valid_order(table) -> tuple[int, ...] | None:
    """A complete valid placement order of ``table``'s assembly, by depth-first search over the pure core
    (lowest part index first; dead-end states are remembered), or None if there is none."""
    dead: set[int] = set()

    def search(state: int) -> list[int] | None:
        if state == table.full_state:
            return []
        if state in dead:
            return None
        for a in table.valid_action_list(state):
            rest = search(state | (1 << a))
            if rest is not None:
                return [a, *rest]
        dead.add(state)
        return None

    order = search(0)
    return None if order is None else tuple(order)


def _or(value, default):
    return default if value is None else value


def cmd_render(args: argparse.Namespace) -> int:
    suffix = Path(args.out).suffix.lower()
    if suffix == ".gif":
        return _render_gif(args)
    if suffix != ".png":
        raise ValueError(f"--out {args.out!r} must end in .png (a still image) or .gif (an animation)")
    if Path(args.out).is_dir():
        raise ValueError(f"--out {args.out!r} is a directory; give a file name ending in .png or .gif")
    if args.sequence is not None:
        raise ValueError("--sequence animates a plan: give --out a .gif path (a .png is a still image)")
    from asp_gym.sim.render import SceneRenderer, save_png

    a = _load_assembly(args.assembly)
    r = SceneRenderer(args.robot, height=_or(args.height, 480), width=_or(args.width, 640))
    save_png(args.out, r.render(a, state=(1 << a.num_parts) - 1 if args.placed else 0))
    r.close()
    print(f"wrote {args.out}")
    return 0


def _render_gif(args: argparse.Namespace) -> int:
    from PIL import Image

    from asp_gym.sim.animation import check_gif_path, render_sequence_gif
    from asp_gym.sim.checker import PlacementChecker

    out = check_gif_path(args.out)
    if args.placed:
        raise ValueError("--placed draws a still image: drop it, or give --out a .png path")
    a = _load_assembly(args.assembly)
    seq = _parse_sequence(args.sequence) if args.sequence is not None else None
    checker = PlacementChecker(args.robot)
    table = checker.table(a)
    if seq is None:
        seq = _first_valid_order(table)
        if seq is None:
            raise ValueError(f"{args.assembly}: no complete valid placement order exists for robot "
                             f"{checker.robot.name!r} (every order reaches a dead end); pass --sequence to "
                             "animate a valid partial one")
    path = render_sequence_gif(a, seq, out, robot=checker.robot, width=_or(args.width, 480),
                               height=_or(args.height, 360), frames_per_part=args.frames_per_part, fps=args.fps,
                               table=table)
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
    from asp_gym.sim.render import save_png
    from asp_gym.text_view import plan_view

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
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
    p.add_argument("--num", type=int, default=5)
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
    p.add_argument("--fps", type=float, default=8.0, help="GIF: frames per second (default 8)")
    p.set_defaults(func=cmd_render)

    p = subparsers.add_parser("env-demo", help="masked-random episodes in AssemblySeq-v0 + a rendered PNG")
    p.add_argument("--out", default="runs/demo")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot", default=None)
    p.set_defaults(func=cmd_env_demo)


def main(argv: list[str] | None = None) -> int:
    """Run only this layer's subcommands (the full command is ``agents.cli:main``)."""
    parser = argparse.ArgumentParser(prog="asp-gym")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    try:
        raise SystemExit(main())
    except (FileNotFoundError, ValueError) as exc:  # one line, like agents.cli:main
        print(f"asp-gym {sys.argv[1] if len(sys.argv) > 1 else ''}: error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
