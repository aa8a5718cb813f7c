"""Up-front checks of what a user names on the command line: output paths and zenoh endpoints.

Every command checks its outputs and endpoints before any work starts, so a mistake is one line
and exit code 2 (a :class:`~mansoc.errors.ConfigError` naming the argument), never a traceback
from deep inside a run, and nothing is left half-written. An output directory may exist (and is
then written into) or not (it is made when the run starts); either way the nearest existing
ancestor must be a writable directory. An endpoint is ``<protocol>/<address>``, zenoh's locator
syntax; a TCP or UDP one to listen on must name a port from 1 to 65535 that is free now, and
so must the live view's WebSocket port.
"""

from __future__ import annotations

import errno
import os
import socket
import tempfile
from pathlib import Path

from mansoc.errors import ConfigError

__all__ = ["PROTOCOLS", "endpoint", "output_dir", "output_file", "server_port"]

PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe", "serial")
"""The locator protocols zenoh speaks."""


def _writable_ancestor(path: Path, what: str) -> None:
    """The nearest existing ancestor of ``path`` must be a writable directory."""
    parent = path.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{parent} is not a directory", field=what)
    _probe(parent, what)


def _probe(directory: Path, what: str) -> None:
    """Write and remove a file in ``directory``: the one test that permissions, read-only
    mounts and pseudo file systems all answer truthfully."""
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=".mansoc-probe-")
    except OSError as exc:
        raise ConfigError(
            f"cannot write in {directory}: {exc.strerror or exc}", field=what
        ) from None
    os.close(fd)
    os.unlink(name)


def output_dir(path: Path, what: str = "--out") -> Path:
    """``path`` as a directory the run may write into (made later, not here)."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{path} exists and is not a directory", field=what)
    if path.is_dir():
        _probe(path, what)
        return path
    _writable_ancestor(path, what)
    return path


def output_file(path: Path, what: str = "-o") -> Path:
    """``path`` as a file the command may write (its directory made if missing)."""
    if path.is_dir():
        raise ConfigError(f"{path} is a directory; name a file", field=what)
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"cannot overwrite {path}", field=what)
    _writable_ancestor(path, what)
    return path


def endpoint(locator: str, *, listen: bool, what: str) -> str:
    """``locator`` checked as a zenoh endpoint (``tcp/127.0.0.1:7447``); with ``listen``, a
    TCP or UDP port must be free to bind now."""
    protocol, sep, address = locator.partition("/")
    if not sep or not address:
        raise ConfigError(
            f"{locator!r} is not an endpoint: give <protocol>/<address>, e.g. tcp/127.0.0.1:7447",
            field=what,
        )
    if protocol not in PROTOCOLS:
        raise ConfigError(
            f"{locator!r}: unknown protocol {protocol!r} (zenoh speaks {', '.join(PROTOCOLS)})",
            field=what,
        )
    if protocol not in ("tcp", "udp"):
        return locator
    host, colon, port_text = address.rpartition(":")
    host = host.strip("[]")
    if not colon or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ConfigError(f"{locator!r}: give host:port with a port from 1 to 65535", field=what)
    if listen:
        _free(host, int(port_text), protocol, locator, what)
    return locator


def server_port(port: int, host: str, what: str) -> int:
    """``port`` checked as one a server (the live view's) can bind on ``host`` now."""
    if not 0 < port < 65536:
        raise ConfigError(f"{port}: give a port from 1 to 65535", field=what)
    _free(host, port, "tcp", f"{host}:{port}", what)
    return port


def _free(host: str, port: int, protocol: str, locator: str, what: str) -> None:
    kind = socket.SOCK_STREAM if protocol == "tcp" else socket.SOCK_DGRAM
    try:
        infos = socket.getaddrinfo(host, port, type=kind)
    except OSError:
        raise ConfigError(f"{locator!r}: cannot resolve host {host!r}", field=what) from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, kind) as s:
        if kind == socket.SOCK_STREAM:  # as a server binds: a port in TIME_WAIT is free
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except OSError as exc:
            busy = exc.errno == errno.EADDRINUSE
            reason = "the port is in use" if busy else (exc.strerror or str(exc))
            raise ConfigError(f"cannot listen on {locator}: {reason}", field=what) from None
