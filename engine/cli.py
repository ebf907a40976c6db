"""``juggle``: the command line.

juggle run [--preset NAME|PATH] [--balls N] [--duration S] [--seed K] [--noise SIGMA_M]
           [--set dotted.key=value ...] [--json]
juggle serve [--preset NAME|PATH] [--host 127.0.0.1] [--port 8080]
juggle presets list | show NAME | validate PATH
juggle robot home PRESET [--write]
juggle eval [--preset NAME|PATH] [--seeds K | --seed-list 1,2,5] [--duration S]
            [--condition NAME ...] [--set k=v ...] [--jobs N] [--address RAY_ADDRESS] [--json]
juggle tune --study NAME [--storage URL] [--param KEY[=LO:HI[:log]] ...] [--objective ...]
            [--trials N] [--seeds K] [--duration S] [--condition ...] [--jobs N] [--address ...]
            [--save-best PRESET] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from . import presets
from .bounds import MAX_DURATION_S
from .files import PROJECT_ROOT, FileAccess, default_roots
from .params import ParamError, Params, parse_assignment, to_json, with_value


def duration(text: str) -> float:
    """``--duration``: simulated seconds, finite, positive and at most MAX_DURATION_S."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value <= 0.0 or value > MAX_DURATION_S:
        raise argparse.ArgumentTypeError(
            f"{text!r}: the duration must be a number of seconds in (0, {MAX_DURATION_S:g}]"
        )
    return value


def _access(args: argparse.Namespace) -> FileAccess:
    return FileAccess.with_dirs(getattr(args, "allow_dir", None))


def _tree(args: argparse.Namespace) -> Params:
    params = presets.load(args.preset)
    overrides = []
    if getattr(args, "balls", None) is not None:
        overrides.append(("balls.count", args.balls))
    if getattr(args, "noise", None) is not None:
        overrides.append(("vision.noise_m", args.noise))
    for text in getattr(args, "set", None) or []:
        overrides.append(parse_assignment(text))
    for key, value in overrides:
        params = with_value(params, key, value)
    return params


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, sim, duration: float, enabled: bool = True) -> None:
        self.sim = sim
        self.duration = duration
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self._last_pct = -1

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        pct = int(fraction * 100)
        if not self.tty and pct // 10 == self._last_pct // 10 and fraction < 1.0:
            return  # a log file gets a line per 10 %
        if pct == self._last_pct and fraction < 1.0:
            return
        self._last_pct = pct
        m = self.sim.metrics
        wall = time.perf_counter() - self.t0
        rtf = self.sim.time / wall if wall > 0 else 0.0
        width = 30
        filled = int(width * fraction)
        line = (
            f"[{'#' * filled}{'.' * (width - filled)}] {pct:3d}% "
            f"t={self.sim.time:6.1f}/{self.duration:g} s  hits {m.hits}  drops {m.drops}"
            f"  {rtf:4.1f}x real time"
        )
        end = "\n" if fraction >= 1.0 or not self.tty else ""
        print(("\r" if self.tty else "") + line, end=end, file=sys.stderr, flush=True)


def cmd_run(args: argparse.Namespace) -> int:
    from .simulation import Simulation

    params = _tree(args)
    sim = Simulation(params, seed=args.seed, access=_access(args))
    progress = Progress(sim, args.duration, enabled=not args.quiet)
    sim.run(args.duration, progress=progress)
    summary = sim.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"{key:24s} {value}")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from webapp.app import serve

    params = _tree(args)
    return serve(
        params,
        host=args.host,
        port=args.port,
        seed=args.seed,
        preset=args.preset,
        access=_access(args),
    )


def cmd_presets(args: argparse.Namespace) -> int:
    if args.action == "list":
        for name in presets.list_presets():
            print(name)
        return 0
    if args.action == "show":
        if not args.target:
            raise ParamError("", "presets show needs a preset NAME")
        print(to_json(presets.load(args.target)), end="")
        return 0
    if args.action == "validate":
        if not args.target:
            raise ParamError("", "presets validate needs a PATH")
        from .world import validate

        params = presets.load(args.target)
        world = validate(params, _access(args))
        for warning in world.warnings:
            print(f"{args.target}: warning: {warning}")
        print(f"{args.target}: valid")
        return 0
    raise ParamError("", f"unknown action {args.action!r}")


def home_target(name_or_path: str, access: FileAccess) -> Path:
    """Where ``robot home --write`` may write a preset: a NAME's file in presets/, or a path
    under the project or an ``--allow-dir`` directory (never the installed descriptions)."""
    path = presets.resolve(name_or_path).resolve()
    writable = [PROJECT_ROOT, *(r for r in access.roots if r not in default_roots())]
    if not any(path == r or r in path.parents for r in writable):
        where = ", ".join(str(r) for r in writable)
        raise ParamError(
            "--write",
            f"{str(path)!r} is outside the directories presets may be written to ({where}); "
            "start with --allow-dir DIR to allow another",
        )
    return path


def cmd_robot(args: argparse.Namespace) -> int:
    from .home import find_home, with_homes

    access = _access(args)
    params = presets.load(args.preset)
    target = home_target(args.preset, access) if args.write else None
    homes = find_home(params, access)
    for h in homes:
        print(
            f"robot.{h.side}.home = {json.dumps(list(h.q))}\n"
            f"  blade {h.position_error_m * 1000:.3f} mm and {h.angle_error_deg:.3f}° from the "
            f"target {[round(x, 4) for x in h.target]} (normal "
            f"{[round(x, 3) for x in h.normal]}); manipulability {h.manipulability:.4f}; "
            f"{h.converged} of the seeds reached it"
        )
    if target is not None:
        presets.write_atomic(with_homes(params, homes), target)
        print(f"wrote {target}")
    return 0


def positive(text: str) -> int:
    """``--seeds``, ``--jobs``, ``--trials``: a whole number ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 1")
    return value


def seed_list(text: str) -> list[int]:
    """``--seed-list 1,2,5``: distinct non-negative integers."""
    try:
        seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of integers") from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"{text!r}: distinct non-negative integers, e.g. 1,2,5")
    return seeds


def _seeds(args: argparse.Namespace) -> list[int] | None:
    if args.seed_list is not None:
        return args.seed_list
    return list(range(args.seeds)) if args.seeds is not None else None


def _print_eval(result: dict) -> None:
    print(
        f"{'seed':>5} {'condition':16} {'hits':>5} {'drops':>5} {'best run':>8} "
        f"{'landing mm':>10} {'peak acc':>8} {'wall s':>7}"
    )
    for r in result["runs"]:
        landing = (r.get("landing_error_mm") or {}).get("median")
        acc = ((r.get("limits") or {}).get("acceleration") or {}).get("peak_ratio")
        print(
            f"{r['seed']:>5} {r['condition'][:16]:16} {r['hits']:>5} {r['drops']:>5} "
            f"{r['max_consecutive_hits']:>8} {landing if landing is not None else '-':>10} "
            f"{acc if acc is not None else '-':>8} {r['wall_time_s']:>7}"
        )
    for key, value in result["overall"].items():
        print(f"{key:24s} {value}")


def cmd_eval(args: argparse.Namespace) -> int:
    from . import distributed, evaluate

    args.preset = args.preset or presets.DEFAULT_PRESET
    params = _tree(args)
    conditions = [evaluate.resolve(c, params) for c in args.condition or ["nominal"]]
    seeds = _seeds(args) or list(range(4))
    tree = evaluate.tree_text(params)
    specs = [
        distributed.RunSpec(tree, seed, cond, args.duration, chunk_s=min(args.duration, 2.0))
        for cond in conditions
        for seed in seeds
    ]
    cluster = distributed.connect(address=args.address, jobs=args.jobs)
    jobs = args.jobs or max(1, int(cluster["cpus"]))
    bar = distributed.Bar("eval", enabled=not args.quiet)
    try:
        result = distributed.evaluate(
            specs, jobs=jobs, allow_dirs=args.allow_dir or (), progress=bar
        )
    except distributed.RunError as e:
        print(f"juggle eval: {e}", file=sys.stderr)
        return 1
    result = {
        "preset": args.preset,
        "duration_s": args.duration,
        "seeds": seeds,
        "conditions": {c.name: c.spec() for c in conditions},
        "ray": {**cluster, "jobs": jobs},
        **result,
    }
    if args.json:
        print(json.dumps(result))
    else:
        _print_eval(result)
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from . import tune

    tree = None
    if args.preset or args.set:
        args.preset = args.preset or presets.DEFAULT_PRESET

        def tree() -> Params:
            return _tree(args)

    result = tune.run_study_cli(args, tree)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:24s} {value}")
    return 0


def _add_eval_args(p: argparse.ArgumentParser, *, default_duration: float | None) -> None:
    p.add_argument("--preset", default=None, help="preset NAME or PATH")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--seeds", type=positive, help="seeds 0..K-1")
    group.add_argument("--seed-list", type=seed_list, help="these seeds, e.g. 1,2,5")
    p.add_argument(
        "--duration", type=duration, default=default_duration, help="simulated s per run"
    )
    p.add_argument(
        "--condition",
        action="append",
        metavar="NAME|A+B|NAME:key=lo:hi,...",
        help="a condition (repeatable: runs are seeds × conditions); built in: nominal, noisy, "
        "alpha_off, drag, launch_spread; A+B applies both; NAME:key=lo:hi,key=*lo:hi@ref,"
        "key=value defines one",
    )
    p.add_argument("--set", action="append", metavar="dotted.key=value", help="set any parameter")
    p.add_argument("--jobs", type=positive, help="runs at once (a local Ray gets this many CPUs)")
    p.add_argument("--address", help="join this Ray cluster (ray start --head) instead")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)


ALLOW_HELP = (
    "a directory robot descriptions (URDF, meshes) may be read from, besides the project "
    "(repeatable)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="juggle", description="Dual-arm ping-pong ball juggler (DART + QP control)."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate headless and print the metrics")
    run.add_argument("--preset", default=presets.DEFAULT_PRESET, help="preset NAME or PATH")
    run.add_argument("--balls", type=int, help="number of balls (balls.count)")
    run.add_argument(
        "--duration",
        type=duration,
        default=60.0,
        help=f"simulated seconds (at most {MAX_DURATION_S:g})",
    )
    run.add_argument("--seed", type=int, default=0, help="random seed (vision noise)")
    run.add_argument("--noise", type=float, help="vision noise σ [m] (vision.noise_m)")
    run.add_argument("--set", action="append", metavar="dotted.key=value", help="set any parameter")
    run.add_argument("--json", action="store_true", help="one JSON object on stdout")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    run.set_defaults(func=cmd_run)

    serve = sub.add_parser("serve", help="start the dashboard")
    serve.add_argument("--preset", default=presets.DEFAULT_PRESET, help="preset NAME or PATH")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8080)
    serve.add_argument("--seed", type=int, default=0)
    serve.add_argument("--set", action="append", metavar="dotted.key=value")
    serve.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    serve.set_defaults(func=cmd_serve)

    pre = sub.add_parser("presets", help="list, show or validate presets")
    pre.add_argument("action", choices=("list", "show", "validate"))
    pre.add_argument("target", nargs="?", help="preset NAME (show) or PATH (validate)")
    pre.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    pre.set_defaults(func=cmd_presets)

    robot = sub.add_parser("robot", help="robot helpers")
    robot_sub = robot.add_subparsers(dest="action", required=True)
    home = robot_sub.add_parser(
        "home",
        help="find each arm's home pose: the blade at its middle nominal impact point, "
        "along its nominal normal",
    )
    home.add_argument("preset", help="preset NAME or PATH")
    home.add_argument(
        "--write", action="store_true", help="write the home poses into the preset (atomically)"
    )
    home.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    home.set_defaults(func=cmd_robot)

    ev = sub.add_parser("eval", help="run a preset over seeds × conditions on Ray")
    _add_eval_args(ev, default_duration=30.0)
    ev.set_defaults(func=cmd_eval)

    tu = sub.add_parser("tune", help="an Optuna study over keys of the tree, runs on Ray")
    _add_eval_args(tu, default_duration=None)
    from .tune import add_tune_args

    add_tune_args(tu)
    tu.set_defaults(func=cmd_tune)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ParamError as e:
        print(f"juggle: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
