"""``juggle``: the command line.

juggle run [--preset NAME|PATH] [--balls N] [--duration S] [--seed K] [--noise SIGMA_M]
           [--set dotted.key=value ...] [--json]
juggle serve [--preset NAME|PATH] [--host 127.0.0.1] [--port 8080]
juggle presets list | show NAME | validate PATH
juggle robot home PRESET [--write]
juggle replay FILE [--host 127.0.0.1] [--port 8080]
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
import os
import sys
import time
from pathlib import Path

from . import presets
from .bounds import MAX_DURATION_S
from .files import PROJECT_ROOT, FileAccess, default_roots
from .params import ParamError, Params, parse_assignment, to_json, with_value
from .params.tree import ParamErrors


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


def _num(x: object, fmt: str = "g", unit: str = "") -> str:
    if x is None:
        return "–"
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        text = format(x, fmt)
        return f"{text} {unit}".rstrip()
    return str(x)


def _dist(d: object, unit: str, fmt: str = ".3g", tail: str = "p95") -> str:
    """``{"median": m, "p95": p}`` → "median m unit, p95 p unit" (– where unknown)."""
    if not isinstance(d, dict):
        return _num(d)
    parts = [f"{k} {_num(v, fmt, unit)}" for k, v in d.items()]
    return ", ".join(parts) if parts else "–"


def _limits(d: object, how: str) -> list[tuple[str, str]]:
    """One row per kind of joint limit: its peak ratio and how often it was exceeded."""
    if not isinstance(d, dict):
        return [(f"joint limits ({how})", "–" if d is None else str(d))]
    rows = []
    for kind, v in d.items():
        name = f"joint {kind} / limit ({how})"
        if v is None:
            why = " (torques only in world.actuation=torque)" if kind == "effort" else ""
            rows.append((name, f"not measured{why}"))
            continue
        peak, over = v.get("peak_ratio"), v.get("over_fraction") or 0.0
        rows.append(
            (name, f"peak {_num(peak, '.2f')}, over the limit in {over * 100:.2g} % of ticks")
        )
    return rows


def format_summary(summary: dict) -> list[str]:
    """The run's numbers as aligned lines with their units (``--json`` gives the raw ones).
    Keys this function does not know are shown too, plainly."""
    s = dict(summary)
    lines: list[tuple[str, str]] = []

    def take(key: str) -> object:
        return s.pop(key, None)

    lines.append(("balls", _num(take("balls"))))
    sim, wall, rtf = take("sim_time_s"), take("wall_time_s"), take("real_time_factor")
    lines.append(
        (
            "simulated",
            f"{_num(sim, '.3f', 's')} in {_num(wall, '.1f', 's')} of wall time "
            f"({_num(rtf, '.2f')}× real time)",
        )
    )
    hits, per_arm = take("hits"), take("hits_per_arm")
    if isinstance(per_arm, list) and len(per_arm) == 2:
        lines.append(("hits", f"{hits} (left {per_arm[0]}, right {per_arm[1]})"))
    else:
        lines.append(("hits", _num(hits)))
    drops, first = take("drops"), take("first_drop_s")
    first_text = "none" if first is None else f"first at {first:.2f} s"
    lines.append(("drops", f"{drops} ({first_text})" if drops else f"{drops}"))
    lines.append(("longest run of hits", _num(take("max_consecutive_hits"))))
    lines.append(("tick", _dist(take("tick_us"), "µs", ".0f")))
    lines.append(("control part of a tick", _dist(take("control_us"), "µs", ".0f")))
    lines.append(("QP solve", _dist(take("qp_us"), "µs", ".1f")))
    lines.append(("QP failures", _num(take("qp_failures"))))
    lines += _limits(take("limits"), "commanded")
    measured = take("limits_measured")
    if measured is not None:
        lines += _limits(measured, "measured")
    lines.append(("limit fallbacks (ticks)", _num(take("limit_fallbacks"))))
    lines.append(("impact error", _dist(take("impact_error_mm"), "mm", ".1f")))
    lines.append(("landing error", _dist(take("landing_error_mm"), "mm", ".1f")))
    hi = take("hit_interval_s")
    if isinstance(hi, dict):
        lines.append(
            (
                "hit interval per racket",
                f"median {_num(hi.get('median'), '.3f', 's')} "
                f"(Shannon's 2F/N: {_num(hi.get('shannon'), '.3f', 's')})",
            )
        )
    ft = take("flight_time_s")
    if isinstance(ft, dict):
        lines.append(
            (
                "flight time",
                f"median {_num(ft.get('median'), '.3f', 's')} "
                f"(planned {_num(ft.get('planned'), '.3f', 's')})",
            )
        )
    alpha = take("alpha")
    if isinstance(alpha, dict):
        lines.append(
            (
                "α",
                f"model {_num(alpha.get('model'), '.3f')}, "
                f"measured at the impacts {_num(alpha.get('measured'), '.3f')}",
            )
        )
    lines.append(("launches", _num(take("launches"))))
    tracks = take("tracks")
    if isinstance(tracks, dict):
        lines.append(
            (
                "observer",
                f"{tracks.get('impacts_modelled', 0)} impacts modelled, "
                f"{tracks.get('recoveries', 0)} tracks restarted",
            )
        )
    lines.append(("seed", _num(take("seed"))))
    warnings = take("robot_warnings") or []
    lines.append(("robot warnings", "; ".join(map(str, warnings)) if warnings else "none"))
    for key, value in s.items():  # keys added later: shown plainly
        if isinstance(value, dict):
            value = ", ".join(f"{k} {_num(v)}" for k, v in value.items())
        lines.append((key.replace("_", " "), _num(value)))
    width = max(len(k) for k, _ in lines)
    return [f"{k:<{width}}  {v}" for k, v in lines]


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
        print("\n".join(format_summary(summary)))
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from webapp.app import serve

    params = _tree(args)
    code = serve(
        params,
        host=args.host,
        port=args.port,
        seed=args.seed,
        preset=args.preset,
        access=_access(args),
        require_token=args.token,
    )
    # serve() has stopped the engine, the dashboard and the server; what is left is the
    # interpreter's own teardown of DART, numba and viser, which takes up to a second.
    # Nothing of ours needs it, and a stopped service should be gone at once.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def cmd_presets(args: argparse.Namespace) -> int:
    if args.action == "list":
        names = presets.list_presets()
        width = max((len(n) for n in names), default=0)
        for name in names:
            text = presets.description(name)
            print(f"{name:<{width}}  {text}".rstrip())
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

        params = presets.load(args.target, every_error=True)
        world = validate(params, _access(args))
        for warning in world.warnings:
            print(f"{args.target}: warning: {warning}")
        print(f"{args.target}: valid")
        return 0
    raise ParamError("", f"unknown action {args.action!r}")


def cmd_replay(args: argparse.Namespace) -> int:
    """The dashboard, showing a replay file exported from it (``webapp.replay``)."""
    from webapp.replay import serve_file

    return serve_file(Path(args.file), host=args.host, port=args.port, access=_access(args))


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


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults in ``--help``, except where there is none to show (None, a flag's False)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or action.help is None:
            return action.help
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    fmt = {"formatter_class": _HelpFormatter}
    parser = argparse.ArgumentParser(
        prog="juggle", description="Dual-arm ping-pong ball juggler (DART + QP control).", **fmt
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate headless and print the metrics", **fmt)
    run.add_argument("--preset", default=presets.DEFAULT_PRESET, help="preset NAME or PATH")
    run.add_argument(
        "--balls", type=int, help="number of balls (balls.count; default: the preset's)"
    )
    run.add_argument(
        "--duration",
        type=duration,
        default=60.0,
        help=f"simulated seconds (at most {MAX_DURATION_S:g})",
    )
    run.add_argument("--seed", type=int, default=0, help="random seed (vision noise)")
    run.add_argument(
        "--noise", type=float, help="vision noise σ [m] (vision.noise_m; default: the preset's)"
    )
    run.add_argument(
        "--set",
        action="append",
        metavar="dotted.key=value",
        help="set any parameter of the tree (repeatable), e.g. controller.k1=30",
    )
    run.add_argument("--json", action="store_true", help="one JSON object on stdout")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    run.set_defaults(func=cmd_run)

    serve = sub.add_parser("serve", help="start the dashboard", **fmt)
    serve.add_argument("--preset", default=presets.DEFAULT_PRESET, help="preset NAME or PATH")
    _listen_args(serve)
    serve.add_argument("--seed", type=int, default=0, help="random seed (vision noise)")
    serve.add_argument(
        "--set",
        action="append",
        metavar="dotted.key=value",
        help="set any parameter of the tree (repeatable), e.g. controller.k1=30",
    )
    serve.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    serve.add_argument(
        "--token",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="ask browsers for a token (printed in the URL to open); by default only when "
        "serving on a non-loopback address",
    )
    serve.set_defaults(func=cmd_serve)

    pre = sub.add_parser(
        "presets",
        help="list, show or validate presets",
        description="list: the presets in presets/ with their descriptions; show NAME: its "
        "full tree as JSON; validate PATH: check every value (all bad keys at once) and load "
        "the robot it names",
        **fmt,
    )
    pre.add_argument("action", choices=("list", "show", "validate"), help="what to do")
    pre.add_argument("target", nargs="?", help="preset NAME (show) or PATH (validate)")
    pre.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    pre.set_defaults(func=cmd_presets)

    robot = sub.add_parser("robot", help="robot helpers", **fmt)
    robot_sub = robot.add_subparsers(dest="action", required=True)
    home = robot_sub.add_parser(
        "home",
        help="find each arm's home pose: the blade at its middle nominal impact point, "
        "along its nominal normal",
        **fmt,
    )
    home.add_argument("preset", help="preset NAME or PATH")
    home.add_argument(
        "--write", action="store_true", help="write the home poses into the preset (atomically)"
    )
    home.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    home.set_defaults(func=cmd_robot)

    replay = sub.add_parser(
        "replay",
        help="open a replay file exported from the dashboard (Run → Replay → Export)",
        description="Start the dashboard paused on a replay file: scrub its timeline to see "
        "any moment of it again. The robot is rebuilt from the tuning stored in the file.",
        **fmt,
    )
    replay.add_argument("file", help="a .npz file exported from the dashboard")
    _listen_args(replay)
    replay.add_argument("--allow-dir", action="append", metavar="DIR", help=ALLOW_HELP)
    replay.set_defaults(func=cmd_replay)

    ev = sub.add_parser("eval", help="run a preset over seeds × conditions on Ray")
    _add_eval_args(ev, default_duration=30.0)
    ev.set_defaults(func=cmd_eval)

    tu = sub.add_parser("tune", help="an Optuna study over keys of the tree, runs on Ray")
    _add_eval_args(tu, default_duration=None)
    from .tune import add_tune_args

    add_tune_args(tu)
    tu.set_defaults(func=cmd_tune)
    return parser


def _listen_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on; any other than loopback prints a URL with an access token",
    )
    parser.add_argument("--port", type=int, default=8080, help="TCP port of the dashboard")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ParamErrors as e:
        print(f"juggle: error: {len(e.errors)} bad entries:", file=sys.stderr)
        for err in e.errors:
            print(f"  {err}", file=sys.stderr)
        return 2
    except ParamError as e:
        print(f"juggle: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
