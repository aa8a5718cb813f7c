"""The blackboard: the paper's dynamic state model, shared by the agents.

Keys are defined once with the type of their value (a frozen dataclass or pydantic model, so a
value read cannot be mutated behind the writer's back). Every entry carries a version, its
writer and its timestamps. Agents never hold the blackboard itself: each gets an
:class:`AgentView` that declares which keys it reads and writes — the arrows of the paper's
Figure 1 — and a write outside the declaration raises :class:`BlackboardPermissionError`.

Readers ``await view.changed(keys)`` and wake when any of those keys is written after the
version they last saw. Each write is handed synchronously to the registered sinks (the MCAP
recorder, the bus bridge), which the agents know nothing about. The blackboard belongs to one
event loop and is not thread-safe; io threads hand data in with ``loop.call_soon_threadsafe``.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Generic, TypeVar, overload

from mansoc.errors import MansocError

__all__ = [
    "AgentView",
    "Blackboard",
    "BlackboardError",
    "BlackboardPermissionError",
    "Entry",
    "Key",
    "Sink",
]

T = TypeVar("T")


class BlackboardError(MansocError):
    """Misuse of the blackboard: unknown key, wrong value type, redefinition."""


class BlackboardPermissionError(BlackboardError):
    """An agent read or wrote a key it did not declare."""


@dataclass(frozen=True)
class Entry:
    """One write: the value, its key's version after the write, who wrote it and when."""

    key: str
    value: Any
    version: int
    writer: str
    t_monotonic: float
    t_wall: float


Sink = Callable[[Entry], None]


class Blackboard:
    """Typed, versioned entries with declared access and change notification."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._types: dict[str, type | tuple[type, ...]] = {}
        self._entries: dict[str, Entry] = {}
        self._waiters: dict[str, set[asyncio.Future[str]]] = {}
        self._sinks: list[Sink] = []
        self._views: dict[str, AgentView] = {}
        self._clock = clock

    # -- schema and wiring --------------------------------------------------------------------
    def define(self, key: str, value_type: type | tuple[type, ...]) -> None:
        """Define ``key`` holding values of ``value_type``."""
        if key in self._types:
            raise BlackboardError(f"key {key!r} is already defined")
        self._types[key] = value_type
        self._waiters[key] = set()

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(self._types)

    def add_sink(self, sink: Sink) -> None:
        self._sinks.append(sink)

    def view(
        self, agent: str, *, reads: Iterable[str] = (), writes: Iterable[str] = ()
    ) -> AgentView:
        """The access of agent ``agent``: it may read ``reads`` and write ``writes``."""
        if agent in self._views:
            raise BlackboardError(f"agent {agent!r} already has a view")
        r, w = frozenset(reads), frozenset(writes)
        unknown = sorted((r | w) - set(self._types))
        if unknown:
            raise BlackboardError(f"agent {agent!r} declares unknown keys: {', '.join(unknown)}")
        view = AgentView(self, agent, r | w, w)
        self._views[agent] = view
        return view

    @property
    def declarations(self) -> Mapping[str, tuple[frozenset[str], frozenset[str]]]:
        """``agent -> (reads, writes)``: the arrows of Figure 1."""
        return {name: (v.reads, v.writes) for name, v in self._views.items()}

    # -- state --------------------------------------------------------------------------------
    def entry(self, key: str) -> Entry | None:
        if key not in self._types:
            raise BlackboardError(f"unknown key {key!r}")
        return self._entries.get(key)

    def version(self, key: str) -> int:
        e = self.entry(key)
        return 0 if e is None else e.version

    def snapshot(self) -> dict[str, Entry]:
        return dict(self._entries)

    def _write(self, writer: str, key: str, value: Any) -> Entry:
        expected = self._types.get(key)
        if expected is None:
            raise BlackboardError(f"unknown key {key!r}")
        if not isinstance(value, expected):
            raise BlackboardError(
                f"{writer} wrote {type(value).__name__} to {key!r}, which holds {expected}"
            )
        entry = Entry(key, value, self.version(key) + 1, writer, self._clock(), time.time())
        self._entries[key] = entry
        waiters, self._waiters[key] = self._waiters[key], set()
        for fut in waiters:
            if not fut.done():
                fut.set_result(key)
        for sink in self._sinks:
            sink(entry)
        return entry


@dataclass(frozen=True)
class Key(Generic[T]):
    """A blackboard key with the type of its value: ``view.read(KEY)`` is a ``T`` (or None
    before the first write) to the type checker too; a key's name is accepted as well."""

    name: str
    type: type[T]

    def __str__(self) -> str:
        return self.name


def _name(key: Key[Any] | str) -> str:
    return key.name if isinstance(key, Key) else key


class AgentView:
    """One agent's declared access to the blackboard."""

    def __init__(
        self, board: Blackboard, agent: str, reads: frozenset[str], writes: frozenset[str]
    ) -> None:
        self._board = board
        self.agent = agent
        self.reads = reads
        self.writes = writes
        self._seen: dict[str, int] = {}

    def _check_read(self, key: str) -> None:
        if key not in self.reads:
            raise BlackboardPermissionError(f"{self.agent} may not read {key!r}")

    @overload
    def read(self, key: Key[T]) -> T | None: ...

    @overload
    def read(self, key: str) -> Any: ...

    def read(self, key: Key[Any] | str) -> Any:
        """The current value of ``key`` (``None`` if never written); marks it seen."""
        key = _name(key)
        self._check_read(key)
        e = self._board.entry(key)
        self._seen[key] = 0 if e is None else e.version
        return None if e is None else e.value

    def need(self, key: Key[T]) -> T:
        """The current value of ``key``, which must have been written (BlackboardError if
        not); marks it seen."""
        value = self.read(key)
        if value is None:
            raise BlackboardError(f"{self.agent} needs {key.name!r}, which has not been written")
        return value

    def entry(self, key: Key[Any] | str) -> Entry | None:
        key = _name(key)
        self._check_read(key)
        e = self._board.entry(key)
        self._seen[key] = 0 if e is None else e.version
        return e

    @overload
    def write(self, key: Key[T], value: T) -> Entry: ...

    @overload
    def write(self, key: str, value: Any) -> Entry: ...

    def write(self, key: Key[Any] | str, value: Any) -> Entry:
        key = _name(key)
        if key not in self.writes:
            raise BlackboardPermissionError(f"{self.agent} may not write {key!r}")
        entry = self._board._write(self.agent, key, value)
        self._seen[key] = entry.version
        return entry

    async def changed(self, keys: Iterable[str], timeout: float | None = None) -> str | None:
        """Wait until one of ``keys`` is written after the version this view last saw.

        Returns the key that changed (at once if one already has), or ``None`` on timeout.
        """
        ks = list(keys)
        for k in ks:
            self._check_read(k)
            if self._board.version(k) > self._seen.get(k, 0):
                return k
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[str] = loop.create_future()
        for k in ks:
            self._board._waiters[k].add(fut)
        try:
            return await asyncio.wait_for(fut, timeout)
        except TimeoutError:
            return None
        finally:
            for k in ks:
                self._board._waiters[k].discard(fut)
