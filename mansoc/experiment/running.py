"""``mansoc run``: a society with its journal (MCAP), its hardware session and its summary.

:func:`run` records the experiment into ``run.mcap`` (the journal is the blackboard's, the
agents' and the scheduler's sink), opens the run's bus when it has hardware or is to be watched
(``--listen``/``--connect``: a :class:`~mansoc.io.bridge.RunPublisher` puts the journal on it and
answers late joiners), opens the hardware session unless the run has none, runs the
society under its :class:`~mansoc.society.agents.phases.PhaseAgent`, and writes
``summary.json`` (sent on the bus too, while it is still open) and ``figure.png``.
"""

from __future__ import annotations

import asyncio
import json
import signal
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, TypeVar

from mansoc import __version__, interrupts
from mansoc.domain import kernels
from mansoc.domain.mesh import MeshObject
from mansoc.errors import ConfigError
from mansoc.experiment.loading import Experiment, gravity
from mansoc.experiment.report import RunRecord, summary
from mansoc.experiment.session import HardwareSession
from mansoc.experiment.wiring import build_society, steady_heap
from mansoc.io.bridge import RunPublisher
from mansoc.io.bus import AsyncBus, BusConfig, free_port
from mansoc.io.journal import BATCH, PLANNING_BATCH, Journal
from mansoc.io.live import LiveView
from mansoc.io.recorder import Recorder
from mansoc.io.scene import SceneBuilder
from mansoc.io.secure import SecureIdentity
from mansoc.io.sensed import SensedObject
from mansoc.society.agents.phases import PhaseAgent
from mansoc.society.scheduler import Scheduler

__all__ = ["RunOptions", "RunResult", "default_out_dir", "run"]

_T = TypeVar("_T")


@dataclass
class RunResult:
    """What ``run`` produced: the summary and where the files are."""

    summary: dict[str, Any]
    out_dir: Path
    mcap: Path
    summary_path: Path
    figure: Path | None

    @property
    def exit_code(self) -> int:
        status = self.summary["status"]
        if status in ("satisfied", "converged", "iteration_limit", "completed"):
            return 0
        return {"aborted": 3, "interrupted": 130}.get(status, 1)


@dataclass
class RunOptions:
    """How to run: hardware mode, bus endpoints and prefix, run id, outputs."""

    hardware: str | None = None  # None: the config's choice
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    prefix: str = "mansoc"
    run_id: str | None = None
    figure: bool = True
    proxy_wait_s: float = 20.0
    on_event: Callable[[str, dict[str, Any]], None] | None = None
    foxglove: int | None = None  # serve the live view to Foxglove on this port
    foxglove_host: str = "127.0.0.1"
    viewer_wait_s: float = 30.0  # with a live view: wait this long for a viewer before starting
    pace: float = 0.0  # s per conditioning iteration and actuation step, at least
    on_live: Callable[[LiveView], None] | None = None  # told when the live view is up
    simulation: str | None = None  # the embedded hand: kinematic | mujoco (None: the config's)
    time_scale: float = 1.0  # the embedded kinematic proxies' simulated seconds per second
    secure: Path | None = None  # a keys directory: mutual TLS and access control (None: config's)
    identity: str | None = None  # with secure: the runtime identity's name (None: the default)
    proxy_nice: int = 0  # the embedded proxies' niceness (mansoc proxy --nice)


def default_out_dir(config_path: Path) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{config_path.stem}-{stamp}"


def _batching(journal: Journal) -> Callable[[str], None]:
    """Planning records batched, and flushed into the planning time when it ends: what follows
    may be a control loop."""

    def on_phase(phase: str) -> None:
        if phase == "conditioning":
            journal.batch_size = PLANNING_BATCH
        elif phase == "conditioned":
            journal.flush()
            journal.batch_size = BATCH

    return on_phase


async def _society(
    exp: Experiment,
    journal: Journal,
    options: RunOptions,
    run_id: str,
    hardware: str,
    out: Path,
    finish: Callable[[RunRecord], None],
    live: LiveView | None,
) -> None:
    scheduler = Scheduler(on_switch=journal.attention, pace=options.pace)
    society = build_society(
        exp,
        scheduler,
        journal.agent,
        journal.blackboard,
        log=journal.log,
        on_phase=_batching(journal),
    )
    society.helpers.append(("recorder-flush", journal.recorder.flush_periodically()))
    phases = society.phases
    bus, endpoints = _open_bus(exp, options, hardware)
    publisher = None
    if bus is not None:
        publisher = RunPublisher(bus.session, bus.keys, run_id)
        journal.subscribe(publisher, blackboard=False)
        journal.subscribe_encoded(publisher.encoded)
    stops = _Stops(phases)
    stops.install()
    try:
        if live is not None:
            await _await_viewer(live, journal, options, stops)
        if bus is not None and hardware != "none" and phases.interrupted is None:
            stops.session = await stops.starting(
                HardwareSession.open(
                    hardware,
                    bus,
                    endpoints,
                    journal=journal,
                    board=society.board,
                    phases=phases,
                    out=out,
                    wait_s=options.proxy_wait_s,
                    proxy_args=_proxy_args(exp, options),
                    sensed=SensedObject(float(exp.obj.contact_model.friction), gravity(exp)),
                    run_id=run_id,
                    secure=secure_dir(exp, options.secure),
                )
            )
        session = stops.session
        if session is not None:
            society.helpers.append(("watchdog", session.link.watchdog()))
            society.helpers.append(("heartbeat", session.heartbeat()))
            society.attach_hand(exp, session.queue)
            if exp.config.execution.states == "intermediate" and society.cond.hand is not None:
                society.helpers.append(
                    ("intermediate", session.send_intermediate(exp, society.board))
                )
            phases.executor = session.executor(exp, society.cond, society.memo)
        sup = await phases.run(society.helpers)
        finish(
            RunRecord(society.cond, phases, scheduler, sup, society.board, society.memo, session)
        )
    finally:
        stops.remove()
        if stops.session is not None:
            await stops.session.close()
        if publisher is not None:
            publisher.close()
        if bus is not None:
            bus.close()


async def _await_viewer(
    live: LiveView, journal: Journal, options: RunOptions, stops: _Stops
) -> None:
    """Put the scene up for the live view (redrawn for each viewer that subscribes), and wait
    for a viewer unless told not to or stopped meanwhile."""
    loop = asyncio.get_running_loop()
    journal.draw()  # /scene and /tf exist before a viewer looks for them

    def redraw(_topic: str) -> None:  # on the server's thread: drawn on the loop's
        loop.call_soon_threadsafe(journal.draw)

    live.on_subscribe = redraw
    if options.on_live is not None:
        options.on_live(live)
    if options.viewer_wait_s <= 0 or stops.phases.interrupted is not None:
        return
    came = await stops.starting(live.wait_for_viewer(options.viewer_wait_s))
    if came is not None:
        waited = f"no viewer on {live.url} after {options.viewer_wait_s:g} s"
        journal.log("info", "live", f"a viewer is watching {live.url}" if came else waited)


def _proxy_args(exp: Experiment, options: RunOptions) -> dict[str, tuple[str, ...]]:
    """The embedded proxies' options: the hand's simulation and its friction, the kinematic
    proxies' time scale, and the niceness of both."""
    sim = options.simulation or exp.config.simulation
    nice: tuple[str, ...] = ("--nice", str(options.proxy_nice)) if options.proxy_nice else ()
    kinematic = nice
    if options.time_scale != 1.0:
        kinematic += ("--time-scale", repr(options.time_scale))
    if sim != "mujoco":
        return {"arm": kinematic, "hand": kinematic}
    hand = (*nice, "--sim", "mujoco")
    if exp.config.sim_friction is not None:
        hand += ("--sim-friction", repr(exp.config.sim_friction))
    return {"arm": kinematic, "hand": hand}


# The commands a run's session forwards to its proxies from any other session, per device and
# second: a tool's status queries pass; a flood does not take the proxies' (or the loop's) time.
FORWARD_COMMANDS_HZ = 50.0


def secure_dir(exp: Experiment, secure: Path | None) -> Path | None:
    """The keys directory of a secure run: ``secure`` (``--secure``), else the config's
    ``bus.secure`` (relative to the config file), else None."""
    if secure is not None:
        return secure
    named = exp.config.bus.secure
    return None if named is None else (exp.path.parent / named)


def bus_config(
    exp: Experiment, options: RunOptions, listen: tuple[str, ...], connect: tuple[str, ...]
) -> BusConfig:
    """The run's bus configuration; secure as the runtime identity when a keys directory is
    given (ConfigError if it lacks that identity, or an identity is named without keys)."""
    keys = secure_dir(exp, options.secure)
    if options.identity is not None and keys is None:
        raise ConfigError("--identity is for --secure", field="--identity")
    secure = None if keys is None else SecureIdentity.load(keys, "runtime", options.identity)
    return BusConfig(
        listen=listen,
        connect=connect,
        prefix=options.prefix,
        secure=secure,
        forward_commands_hz=FORWARD_COMMANDS_HZ,
    )


def _open_bus(
    exp: Experiment, options: RunOptions, hardware: str
) -> tuple[AsyncBus | None, list[str]]:
    """The run's bus, when it has hardware or is to be watched (``--listen``/``--connect``):
    it listens on a free loopback port unless told where (always, for embedded proxies to
    connect to). Its endpoints, the listening ones first."""
    listen, connect = options.listen, options.connect
    if hardware == "none" and not listen and not connect:
        return None, []
    if not listen and (hardware == "embedded" or not connect):
        listen = (f"tcp/127.0.0.1:{free_port()}",)
    config = bus_config(exp, options, listen, connect)
    bus = AsyncBus.open(config)
    return bus, list(config.endpoints)


class _Stops:
    """SIGINT and SIGTERM stop the run cleanly: the hardware queue is halted, the phases end at
    the halt (or never start), the summary says ``interrupted`` and the files are complete;
    during start-up the hardware session being opened is cancelled, and closes what it
    started."""

    def __init__(self, phases: PhaseAgent) -> None:
        self.phases = phases
        self.session: HardwareSession | None = None
        self._opening: asyncio.Future[Any] | None = None  # a start-up step under way

    def install(self) -> None:
        """The loop's handlers in place of start-up's; a request that came during start-up
        (``mansoc.interrupts``) stops the run now, before anything has started."""
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._stop, sig)
        early = interrupts.pending()
        if early is not None:
            self._stop(early)

    def remove(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)

    async def starting(self, opening: Coroutine[Any, Any, _T]) -> _T | None:
        """What ``opening`` (a start-up step: the hardware session, the wait for a viewer)
        gives, or None when the user stopped the run meanwhile."""
        step: asyncio.Future[_T] = asyncio.ensure_future(opening)
        self._opening = step
        try:
            return await step
        except asyncio.CancelledError:
            if self.phases.interrupted is None:
                raise
            return None
        finally:
            self._opening = None

    def _stop(self, sig: signal.Signals) -> None:
        reason = f"interrupted by {sig.name}"
        if self.session is not None:
            self.session.queue.halt(reason)
        if self.phases.interrupt(reason) and self._opening is not None:
            self._opening.cancel()


def run(
    exp: Experiment, out_dir: Path | None = None, options: RunOptions | None = None
) -> RunResult:
    """Condition the grasp of ``exp`` (and execute it on the proxies), writing run.mcap,
    summary.json and figure.png to ``out_dir``."""
    opts = options or RunOptions()
    hardware = opts.hardware or exp.config.hardware
    if exp.hand is None:
        hardware = "none"  # nothing for a hand or an arm to do
    bus_config(exp, opts, (), ())  # a bad keys directory refused before anything is written
    out = out_dir or default_out_dir(exp.path)
    out.mkdir(parents=True, exist_ok=True)
    run_id = opts.run_id or f"{exp.config.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    mcap_path = out / "run.mcap"
    metadata = {
        "experiment": {
            "name": exp.config.name,
            "path": str(exp.path),
            "yaml": exp.path.read_text(encoding="utf-8"),
        },
        "mansoc": {"version": __version__, "run_id": run_id, "hardware": hardware},
    }
    if isinstance(exp.obj.surface, MeshObject):  # the figure's outline of it (no file to read)
        from mansoc.io.plots import mesh_outlines  # matplotlib: only where a figure is drawn

        metadata["object"] = mesh_outlines(exp.obj.surface.mesh.vertices)
    error_initial = exp.contacts.evaluate(exp.task).error
    kernels.ready()  # process set-up, not the run's time
    t_start = time.perf_counter()
    palm = None
    if exp.hand is not None:
        ps = exp.hand.model.palm_size
        palm = (float(ps[0]), float(ps[1]), float(ps[2]))
    scene = SceneBuilder(exp.obj.surface, exp.obj.contact_model.friction, palm)
    with Recorder(mcap_path, metadata=metadata) as recorder:
        journal = Journal(recorder, scene)
        if opts.on_event is not None:
            journal.subscribe(opts.on_event)
        journal.log("info", "experiment", f"run {run_id} of {exp.config.name} started")
        result: dict[str, Any] = {}

        def finish(record: RunRecord) -> None:
            journal.flush()  # the final state drawn before the messages are counted
            sup = record.sup
            if sup.status == "failed" and record.phases.stopped is None:
                journal.log("error", sup.agent or "?", sup.error or "failed", sup.traceback)
            result.update(summary(exp, record, error_initial, t_start))
            result["run_id"] = run_id
            result["messages_logged"] = recorder.messages + 1
            journal.summary(result)

        live = None
        if opts.foxglove is not None:
            live = LiveView(
                recorder.context, opts.foxglove, host=opts.foxglove_host, name=f"mansoc {run_id}"
            )
        try:
            with steady_heap():
                asyncio.run(_society(exp, journal, opts, run_id, hardware, out, finish, live))
        finally:
            if live is not None:
                live.stop()
    summary_path = out / "summary.json"
    summary_path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    fig_path: Path | None = None
    if opts.figure:
        from mansoc.io.plots import plot_run

        fig_path = out / "figure.png"
        plot_run(mcap_path, fig_path)
    return RunResult(result, out, mcap_path, summary_path, fig_path)
