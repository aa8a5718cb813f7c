"""The ``mansoc`` command: parses arguments, calls experiment/io, maps errors to exit codes.

Exit codes: 0 success, 2 bad input (one line naming the file or field, no
traceback), 3 run aborted, 1 a bug (the traceback is printed).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mansoc import __version__
from mansoc.errors import ConfigError, MansocError

if TYPE_CHECKING:
    from mansoc.experiment import Experiment, RunResult
    from mansoc.io.live import LiveView
    from mansoc.io.replay import RunLog

__all__ = ["EXIT_ABORTED", "EXIT_BAD_INPUT", "EXIT_BUG", "EXIT_OK", "main"]

EXIT_OK, EXIT_BUG, EXIT_BAD_INPUT, EXIT_ABORTED = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"mansoc: error: {message} (see --help)\n")


def _loaded(args: argparse.Namespace) -> Experiment:
    """The experiment ``args.config``, its loading's warnings (an open mesh) on stderr."""
    from mansoc.experiment import load

    exp = load(args.config, progress=not args.quiet)
    _warn(exp.warnings)
    return exp


def _warn(warnings: tuple[str, ...]) -> None:
    for warning in warnings:
        print(f"mansoc: warning: {warning}", file=sys.stderr)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from mansoc.experiment import evaluate

    exp = _loaded(args)
    print(json.dumps(evaluate(exp), indent=2 if args.pretty else None))
    return EXIT_OK


def _cmd_mesh(args: argparse.Namespace) -> int:
    from mansoc.config.meshes import load_mesh

    loaded = load_mesh(args.file, scale=args.scale, field="file")
    s = loaded.surface
    lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
    report = {
        "file": str(args.file),
        "faces": len(s.faces),
        "vertices": len(s.vertices),
        "closed": s.watertight,
        "volume_m3": loaded.volume,
        "center_in_file": list(loaded.center_in_file),
        "extent_m": [float(x) for x in hi - lo],
        "torque_scale_m": s.torque_scale,
        "boundary_edges": int((s.neighbours < 0).sum()),
        "warnings": list(loaded.warnings),
    }
    _warn(loaded.warnings)
    print(json.dumps(report, indent=2 if args.pretty else None))
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    exp = _loaded(args)
    print(f"{args.config}: ok ({exp.config.name}, {len(exp.contact_names)} contacts)")
    return EXIT_OK


def _endpoints(args: argparse.Namespace) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The ``--listen`` and ``--connect`` endpoints, checked (ConfigError, exit 2)."""
    from mansoc.io.checks import endpoint

    listen = tuple(endpoint(e, listen=True, what="--listen") for e in args.listen or ())
    connect = tuple(endpoint(e, listen=False, what="--connect") for e in args.connect or ())
    return listen, connect


def _exposure(listen: tuple[str, ...], secure: Path | None, insecure: bool) -> None:
    """Listening beyond loopback needs ``--secure`` (or ``--insecure``, warned once)."""
    from mansoc.io.secure import is_loopback

    exposed = [e for e in listen if not is_loopback(e)]
    if not exposed or secure is not None:
        return
    if not insecure:
        raise ConfigError(
            f"listening on {exposed[0]} lets anyone who reaches it command the hardware:"
            " give --secure DIR (mansoc keys init DIR), or --insecure to allow it",
            field="--listen",
        )
    print(
        f"mansoc: warning: listening on {', '.join(exposed)} without --secure: anyone who"
        " reaches it may command the hardware",
        file=sys.stderr,
    )


def _secure_config(
    args: argparse.Namespace,
    role: str,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
) -> Any:
    """The session's BusConfig, as ``role``'s identity with ``--secure``; listening beyond
    loopback refused without it."""
    from mansoc.io.bus import BusConfig
    from mansoc.io.secure import SecureIdentity

    _exposure(listen, args.secure, args.insecure)
    if args.identity is not None and args.secure is None:
        raise ConfigError("--identity is for --secure", field="--identity")
    secure = None if args.secure is None else SecureIdentity.load(args.secure, role, args.identity)
    return BusConfig(listen=listen, connect=connect, prefix=args.prefix, secure=secure)


def _cmd_run(args: argparse.Namespace) -> int:
    from mansoc import interrupts

    interrupts.defer()  # before the heavy imports: a Ctrl-C from now on ends in clean files
    try:
        return _run_command(args)
    finally:
        interrupts.restore()


def _run_command(args: argparse.Namespace) -> int:
    from mansoc.experiment import default_out_dir
    from mansoc.experiment.running import secure_dir
    from mansoc.io.checks import output_dir
    from mansoc.io.console import print_summary

    exp = _loaded(args)
    out = output_dir(args.out or default_out_dir(exp.path))
    listen, connect = _endpoints(args)
    _exposure(listen, secure_dir(exp, args.secure), args.insecure)
    _live_options(args)
    made = not out.exists()
    try:
        result = _run_live(args, exp, out, listen, connect)
    except BaseException:
        if made and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # nothing was written: no empty folder left behind
        raise
    files = {"mcap": str(result.mcap), "summary": str(result.summary_path)}
    if result.figure is not None:
        files["figure"] = str(result.figure)
    if not args.quiet:
        print_summary(result.summary, files)
    if result.summary["status"] == "interrupted":
        print(f"mansoc: {result.summary['reason']}: the files are in {out}", file=sys.stderr)
    elif args.quiet and result.exit_code != 0:
        print(f"mansoc: {result.summary['status']}: {result.summary['reason']}", file=sys.stderr)
    return result.exit_code


def _live_options(args: argparse.Namespace) -> None:
    """``--foxglove``, ``--viewer-wait``, ``--pace`` and ``--time-scale`` checked (ConfigError,
    exit 2)."""
    from mansoc.io.checks import server_port

    if args.foxglove is not None:
        server_port(args.foxglove, "127.0.0.1", "--foxglove")
    if args.viewer_wait < 0:
        raise ConfigError("--viewer-wait must not be negative")
    if getattr(args, "pace", None) is not None and not 0 <= args.pace <= 10:
        raise ConfigError("--pace must be from 0 to 10 seconds")
    _time_scale(getattr(args, "time_scale", None))


def _announce(view: LiveView, wait: float) -> None:
    waiting = f": waiting up to {wait:g} s for a viewer" if wait > 0 else ""
    print(
        f"mansoc: live view on {view.url} (Foxglove: open a connection, Foxglove WebSocket;"
        f" layout docs/foxglove-layout.json){waiting}",
        file=sys.stderr,
        flush=True,
    )


def _run_live(
    args: argparse.Namespace,
    exp: Experiment,
    out: Path,
    listen: tuple[str, ...],
    connect: tuple[str, ...],
) -> RunResult:
    from mansoc.experiment import RunOptions, run
    from mansoc.io.console import LiveView

    with LiveView(exp.config.name) as live:
        options = RunOptions(
            hardware=args.hardware,
            listen=listen,
            connect=connect,
            prefix=args.prefix,
            run_id=args.run_id,
            figure=not args.no_figure,
            on_event=live if live.enabled else None,
            foxglove=args.foxglove,
            viewer_wait_s=args.viewer_wait,
            pace=args.pace if args.pace is not None else (1 / 30 if args.foxglove else 0.0),
            on_live=lambda view: _announce(view, args.viewer_wait),
            simulation=args.sim,
            time_scale=_time_scale(args.time_scale),
            secure=args.secure,
            identity=args.identity,
            proxy_nice=_nice(args.proxy_nice, "--proxy-nice"),
        )
        return run(exp, out, options)


def _cmd_replay(args: argparse.Namespace) -> int:
    from mansoc.io.checks import output_file
    from mansoc.io.console import print_story
    from mansoc.io.replay import read_run, recover, story

    if args.recover:
        if args.output is None:
            raise ConfigError("--recover needs -o FIXED.mcap")
        output_file(args.output)
        count, complete = recover(args.mcap, args.output)
        state = "was complete" if complete else "was cut short"
        print(f"{args.output}: {count} messages recovered ({args.mcap} {state})")
        return EXIT_OK
    _live_options(args)
    if (args.foxglove is not None or args.publish) and args.speed <= 0:
        raise ConfigError("--speed must be positive")
    log = read_run(args.mcap)
    if args.foxglove is not None:
        return _serve_replay(args, log)
    if args.publish:
        return _publish_replay(args, log)
    st = story(log)
    if args.json:
        print(json.dumps(st, indent=2))
    else:
        print_story(st)
    return EXIT_OK


def _serve_replay(args: argparse.Namespace, log: RunLog) -> int:
    from mansoc.io.live import serve_replay

    sent, came = serve_replay(
        log,
        args.foxglove,
        speed=args.speed,
        wait=args.viewer_wait,
        on_ready=lambda view: _announce(view, args.viewer_wait),
    )
    print(f"served {sent} messages to the live view")
    if not came:
        print("mansoc: no viewer came to the live view", file=sys.stderr)
    return EXIT_OK


def _publish_replay(args: argparse.Namespace, log: RunLog) -> int:
    from mansoc.io.bus import free_port
    from mansoc.io.replay import publish_replay

    listen, connect = _endpoints(args)
    if not listen and not connect:
        listen = (f"tcp/127.0.0.1:{free_port()}",)
    config = _secure_config(args, "runtime", listen, connect)
    original = log.metadata.get("mansoc", {}).get("run_id", args.mcap.stem)
    run_id = args.run_id or f"replay-{original}"
    done = publish_replay(log, config, run_id, speed=args.speed, delay=args.delay)
    print(f"replayed {done.messages} messages as run {run_id}")
    if not done.subscribed:
        where = ", ".join(config.endpoints)
        print(
            f"mansoc: nobody was subscribed to {args.prefix}/run/{run_id}/** on {where}"
            " (start `mansoc monitor --listen EP` first, then replay with --connect EP)",
            file=sys.stderr,
        )
    return EXIT_OK


def _cmd_monitor(args: argparse.Namespace) -> int:
    import asyncio

    from mansoc.io.monitor import monitor

    listen, connect = _endpoints(args)
    if not listen and not connect:
        raise ConfigError("monitor needs --connect (a runtime's or router's endpoint) or --listen")
    config = _secure_config(args, "monitor", listen, connect)
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(
            monitor(config, args.run, duration=args.duration, until_summary=args.until_summary)
        )
    return EXIT_OK


def _cmd_plot(args: argparse.Namespace) -> int:
    from mansoc.io.checks import output_file
    from mansoc.io.plots import plot_run

    out = plot_run(args.mcap, output_file(args.output))
    print(out)
    return EXIT_OK


def _nice(value: int | None, option: str) -> int:
    """A niceness option's value (0 when not given); ConfigError outside 0..19."""
    if value is None:
        return 0
    if not 0 <= value <= 19:
        raise ConfigError(f"{option} must be from 0 to 19")
    return value


def _cmd_proxy(args: argparse.Namespace) -> int:
    from mansoc.io.keys import role_of_device

    listen, connect = _endpoints(args)
    if not listen and not connect:
        raise ConfigError("a proxy needs --connect (the runtime's endpoint) or --listen")
    os.nice(_nice(args.nice, "--nice"))  # before any thread starts: its threads inherit it
    config = _secure_config(args, role_of_device(args.device), listen, connect)
    parent = args.parent_pid
    if parent is None and args.exit_with_parent:
        parent = os.getppid()
    scale = _time_scale(args.time_scale)
    if args.device == "arm":
        from mansoc.io.proxies.arm import ArmProxy

        return ArmProxy(config, rate_hz=args.rate or 50.0, time_scale=scale).serve(
            parent_pid=parent
        )
    from mansoc.config import hand_model_path, load_hand_model

    model = load_hand_model(hand_model_path(args.hand_model))
    if args.sim == "mujoco":
        from mansoc.io.proxies.sim.hand import STATE_HZ, SimHandProxy

        if scale != 1.0:
            raise ConfigError("--time-scale is for the kinematic hand: MuJoCo runs in real time")

        if args.sim_friction is not None and not 0 <= args.sim_friction <= 10:
            raise ConfigError("--sim-friction must be from 0 to 10")
        return SimHandProxy(
            config, model, rate_hz=args.rate or STATE_HZ, sim_friction=args.sim_friction
        ).serve(parent_pid=parent)
    from mansoc.io.proxies.hand import HandProxy

    return HandProxy(config, model, rate_hz=args.rate or 50.0, time_scale=scale).serve(
        parent_pid=parent
    )


def _cmd_catalogue(args: argparse.Namespace) -> int:
    """``mansoc catalogue CONFIG --out DIR`` sweeps; ``mansoc catalogue show DIR`` prints."""
    if args.target in ("show", "plot"):
        if args.directory is None:
            raise ConfigError(f"catalogue {args.target}: give the catalogue's directory")
        if args.target == "plot":
            from mansoc.io.atlas import plot_catalogue

            for path in plot_catalogue(Path(args.directory)):
                print(path)
            return 0
        return _catalogue_show(Path(args.directory), args.top)
    if args.directory is not None:
        raise ConfigError(f"catalogue: unexpected argument {args.directory!r}")
    if args.out is None:
        raise ConfigError("catalogue: --out DIR is required")
    from mansoc.domain.catalogue import LEVELS

    if args.level not in LEVELS:
        raise ConfigError(f"--level must be one of {', '.join(map(str, LEVELS))}")
    if not 1 <= args.rolls <= 360:
        raise ConfigError("--rolls must be from 1 to 360")
    if args.grid is not None and not args.basins:
        raise ConfigError("--grid is a basin map's: give --basins too")
    nu, nv = args.grid if args.grid is not None else (72, 9)
    if not (1 <= nu <= 3600 and 1 <= nv <= 3600):
        raise ConfigError("--grid NU NV: each from 1 to 3600")
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError("--workers must be 1 or more")
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from mansoc.experiment.catalogue import Sweep, sweep

    spec = Sweep(Path(args.target), args.level, args.rolls, (nu, nv) if args.basins else None)
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        disable=args.quiet,
        transient=True,
    ) as bar:
        task = bar.add_task(spec.table, total=spec.size)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        result = sweep(spec, args.out, workers=workers, progress=progress, ray_address=args.ray)
    if not args.quiet:
        print(
            f"{spec.table}: {result.rows} rows in {args.out} ({result.added} added by this run,"
            f" {result.retried} chunks retried, {result.wall_s:.1f} s)"
        )
    return 0


def _catalogue_show(directory: Path, top: int) -> int:
    from rich.console import Console
    from rich.table import Table

    from mansoc.io.table import ranked, read_table

    rows = read_table(directory).to_pylist()
    best = ranked(rows)
    print(f"{directory}: the best {min(top, len(best))} of {len(rows)} approaches")
    table = Table()
    for name in ("approach", "roll°", "status", "it", "error", "k*", "∫ error", "fingers", "arm"):
        table.add_column(name)
    for r in best[:top]:
        table.add_row(
            f"({r['approach_x']:+.3f}, {r['approach_y']:+.3f}, {r['approach_z']:+.3f})",
            f"{r['roll_deg']:.0f}",
            r["status"],
            str(r["iterations"]),
            f"{r['error_final']:.6g}",
            "—" if r["task_scale_final"] is None else f"{r['task_scale_final']:.4g}",
            f"{r['integrated_error']:.4g}",
            str(r["fingers_reaching"]),
            {True: "yes", False: "no", None: "—"}[r["arm_reaches"]],
        )
    Console(width=None if sys.stdout.isatty() else 140).print(table)  # piped: no wrapping
    return 0


def _time_scale(value: float | None) -> float:
    """``--time-scale``: simulated seconds per wall second, from 0.1 to 20."""
    if value is None:
        return 1.0
    if not 0.1 <= value <= 20:
        raise ConfigError("--time-scale must be from 0.1 to 20")
    return value


def _cmd_keys(args: argparse.Namespace) -> int:
    """``mansoc keys init DIR``, ``keys add DIR --role R --name N``, ``keys show DIR``,
    ``keys config DIR --role R`` (the zenoh configuration that identity's sessions use)."""
    from mansoc.io.keys import KeyStore, add_identity, init_keys

    if args.action == "init":
        if args.role is not None or args.name is not None:
            raise ConfigError("init makes every role's identity: --role and --name are for add")
        made = init_keys(args.directory, force=args.force, hosts=args.host or (), days=args.days)
        print(
            f"{args.directory}: a CA and {len(made)} identities ({', '.join(i.name for i in made)})"
        )
        return EXIT_OK
    if args.action == "add":
        if args.role is None:
            raise ConfigError("add needs --role", field="--role")
        name = args.name or args.role
        made_one = add_identity(
            args.directory, args.role, name, force=args.force, hosts=args.host or (), days=args.days
        )
        print(f"{args.directory}: {made_one.name} ({made_one.role}) until {made_one.not_after}")
        return EXIT_OK
    if args.action == "config":
        from mansoc.io.secure import SecureIdentity, session_config

        secure = SecureIdentity.load(args.directory, args.role or "runtime", args.name)
        print(json.dumps(session_config(secure, args.prefix), indent=2))
        return EXIT_OK
    for identity in KeyStore(args.directory).identities():
        print(f"{identity.name:<16} {identity.role:<11} until {identity.not_after}")
    return EXIT_OK


def _cmd_schema(args: argparse.Namespace) -> int:
    from mansoc.config import ExperimentConfig

    print(json.dumps(ExperimentConfig.model_json_schema(), indent=2))
    return EXIT_OK


def _bus_options(p: argparse.ArgumentParser, *, connect_first: bool = False) -> None:
    listen = ("--listen", "zenoh endpoint to listen on")
    connect = ("--connect", "zenoh endpoint to connect to")
    for flag, text in (connect, listen) if connect_first else (listen, connect):
        p.add_argument(flag, metavar="EP", action="append", help=text)
    p.add_argument("--prefix", default="mansoc", help="key expression prefix (default mansoc)")
    p.add_argument(
        "--secure",
        type=Path,
        metavar="DIR",
        help="mutual TLS and access control with the keys in DIR (mansoc keys init; docs/bus.md)",
    )
    p.add_argument("--identity", metavar="NAME", help="with --secure: the identity to be")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="allow listening beyond loopback without --secure (anyone reaching it may command)",
    )


def _live_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--foxglove",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="serve a live view to Foxglove on ws://localhost:PORT (default 8765)",
    )
    p.add_argument(
        "--viewer-wait",
        type=float,
        default=30.0,
        metavar="S",
        help="with --foxglove: wait up to S seconds for a viewer before starting (default 30)",
    )


def _add_planning(sub: Any) -> None:
    p = sub.add_parser("evaluate", help="evaluate a config's starting contact set (JSON)")
    p.add_argument("config", type=Path, metavar="CONFIG")
    p.add_argument("--pretty", action="store_true", help="indent the JSON")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("mesh", help="read a mesh object file and report it (JSON; docs/meshes.md)")
    p.add_argument("file", type=Path, metavar="FILE", help="STL, OBJ, PLY or GLB")
    p.add_argument("--scale", type=float, default=1.0, help="metres per file unit (default 1)")
    p.add_argument("--pretty", action="store_true", help="indent the JSON")
    p.set_defaults(func=_cmd_mesh)

    p = sub.add_parser("validate", help="check an experiment file (schema, hand model, fingers)")
    p.add_argument("config", type=Path, metavar="CONFIG")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("run", help="condition a grasp; write run.mcap, summary.json, figure.png")
    p.add_argument("config", type=Path, metavar="CONFIG")
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="output directory (default runs/<stem>-<time>)"
    )
    p.add_argument(
        "--hardware", choices=("embedded", "external", "none"), help="override the config"
    )
    p.add_argument(
        "--sim",
        choices=("kinematic", "mujoco"),
        help="the embedded hand proxy: kinematic or mujoco physics (overrides the config)",
    )
    _time_scale_argument(p, "the embedded kinematic proxies move K times faster than real time")
    p.add_argument(
        "--proxy-nice",
        type=int,
        metavar="N",
        help="the embedded proxies at niceness N, 0 to 19, below the run's control loop"
        " (default 0: docs/performance.md)",
    )
    _bus_options(p)
    p.add_argument("--run-id", help="the run's id on the bus (default <name>-<time>)")
    _live_arguments(p)
    p.add_argument(
        "--pace",
        type=float,
        metavar="S",
        help="at least S seconds per conditioning iteration and actuation step, so a viewer"
        " can follow (default 1/30 with --foxglove, else 0)",
    )
    p.add_argument("--no-figure", action="store_true", help="skip figure.png")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, live view or table")
    p.set_defaults(func=_cmd_run)


def _add_reading(sub: Any) -> None:
    p = sub.add_parser("replay", help="a run's story from its MCAP file; --publish; --recover")
    p.add_argument("mcap", type=Path, metavar="RUN.mcap")
    p.add_argument("--json", action="store_true", help="the story as JSON")
    p.add_argument("--publish", action="store_true", help="put the run back on the bus")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1)")
    p.add_argument("--run-id", help="run id on the bus (default replay-<original id>)")
    p.add_argument(
        "--delay", type=float, default=2.0, help="wait up to this long for a subscriber (s)"
    )
    _bus_options(p)
    _live_arguments(p)
    p.add_argument("--recover", action="store_true", help="rebuild a readable file: -o FIXED.mcap")
    p.add_argument("-o", "--output", type=Path, metavar="FIXED.mcap")
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("monitor", help="watch a run (live or replayed) on the bus")
    _bus_options(p, connect_first=True)
    p.add_argument("--run", metavar="ID", help="only this run (default: every run)")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument(
        "--until-summary", action="store_true", help="stop when the run's summary arrives"
    )
    p.set_defaults(func=_cmd_monitor)

    p = sub.add_parser("plot", help="draw a run's figure from its MCAP file")
    p.add_argument("mcap", type=Path, metavar="RUN.mcap")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.png")
    p.set_defaults(func=_cmd_plot)


def _time_scale_argument(p: argparse.ArgumentParser, text: str) -> None:
    p.add_argument("--time-scale", type=float, metavar="K", help=text + " (default 1)")


def _add_proxy(sub: Any) -> None:
    p = sub.add_parser("proxy", help="run a hardware proxy process (PUMA 560 arm, Utah/MIT hand)")
    p.add_argument("device", choices=("arm", "hand"))
    _bus_options(p)
    p.add_argument(
        "--rate", type=float, help="state publishing rate, Hz (50; 500 for a simulated hand)"
    )
    p.add_argument("--hand-model", default="utah_mit", help="hand model name or file (hand only)")
    p.add_argument(
        "--sim",
        choices=("kinematic", "mujoco"),
        default="kinematic",
        help="the hand: kinematic (moves to commanded postures) or mujoco (physics)",
    )
    p.add_argument(
        "--sim-friction",
        type=float,
        metavar="MU",
        help="with --sim mujoco: the friction the physics uses, whatever the object's μ",
    )
    _time_scale_argument(p, "simulated motion K times faster than real time (kinematic only)")
    p.add_argument(
        "--nice",
        type=int,
        metavar="N",
        help="run at niceness N, 0 to 19 (below a runtime on the same cores: its control loop"
        " gets them first)",
    )
    p.add_argument(
        "--exit-with-parent", action="store_true", help="stop when the parent process dies"
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        metavar="PID",
        help="stop when process PID (the runtime that started this proxy) is no longer the parent",
    )
    p.set_defaults(func=_cmd_proxy)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mansoc",
        description="The Manipulation Society: grasp conditioning as a society of agents.",
    )
    parser.add_argument("--version", action="version", version=f"mansoc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    _add_planning(sub)
    _add_reading(sub)
    _add_proxy(sub)
    p = sub.add_parser(
        "catalogue",
        help="sweep approaches round the object into a table (docs/catalogue.md); show, plot",
    )
    p.add_argument(
        "target", metavar="CONFIG|show|plot", help="the experiment to sweep, or show, or plot"
    )
    p.add_argument("directory", nargs="?", metavar="DIR", help="with show or plot: the catalogue")
    p.add_argument("--out", type=Path, metavar="DIR", help="the catalogue's directory")
    p.add_argument("--level", type=int, default=2, help="icosphere level 0-3 (default 2: 162)")
    p.add_argument("--rolls", type=int, default=4, help="rolls about each approach (default 4)")
    p.add_argument("--workers", type=int, help="worker processes (default: every core)")
    p.add_argument(
        "--ray",
        metavar="auto|ADDRESS",
        help="run as Ray tasks on a Ray cluster (auto: the one this machine belongs to)",
    )
    p.add_argument(
        "--basins",
        action="store_true",
        help="a basin map instead: the one free contact released over a (u, v) grid",
    )
    p.add_argument(
        "--grid", type=int, nargs=2, metavar=("NU", "NV"), help="the basin grid (default 72 9)"
    )
    p.add_argument("--top", type=int, default=10, help="with show: how many (default 10)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=_cmd_catalogue)
    p = sub.add_parser(
        "keys",
        help="the secure bus's keys: a CA and one identity per role; config prints the zenoh"
        " configuration a role's session uses (docs/bus.md)",
    )
    p.add_argument("action", choices=("init", "add", "show", "config"))
    p.add_argument("directory", type=Path, metavar="DIR")
    p.add_argument("--role", help="with add or config: runtime, proxy-arm, proxy-hand or monitor")
    p.add_argument("--name", help="with add or config: the identity's name (default: the role)")
    p.add_argument("--prefix", default="mansoc", help="with config: the key prefix (mansoc)")
    p.add_argument("--force", action="store_true", help="overwrite keys that exist")
    p.add_argument(
        "--host",
        action="append",
        metavar="NAME|IP",
        help="a host the identity's endpoints use besides loopback (repeatable)",
    )
    p.add_argument("--days", type=int, default=365, help="validity of the identities (default 365)")
    p.set_defaults(func=_cmd_keys)
    p = sub.add_parser("schema", help="print the experiment JSON Schema")
    p.set_defaults(func=_cmd_schema)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
        return code
    except ConfigError as exc:
        print(f"mansoc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MansocError as exc:
        print(f"mansoc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
