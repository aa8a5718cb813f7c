"""Stop requests (SIGINT, SIGTERM) that arrive while ``mansoc run`` is still starting.

Python's own handlers would end the process wherever the request lands — inside an import, a
config check, the workspace model's loading — and leave nothing behind but a traceback. So
``mansoc run`` calls :func:`defer` first thing: the first request is remembered and start-up
goes on; the run, once its event loop is up (:class:`~mansoc.experiment.running` installs its
own handlers there), finds it with :func:`pending` and stops at once, before any agent or proxy
starts, with status ``interrupted`` and complete files. A second request while start-up still
runs quits at once (KeyboardInterrupt: exit 130, nothing written). This module imports nothing
heavy: it is in place within milliseconds of the process starting.
"""

from __future__ import annotations

import signal
from types import FrameType

__all__ = ["defer", "pending", "restore"]

_STOPS = (signal.SIGINT, signal.SIGTERM)
_pending: list[signal.Signals] = []


def _remember(signum: int, frame: FrameType | None) -> None:
    if _pending:  # asked twice: quit now
        raise KeyboardInterrupt
    _pending.append(signal.Signals(signum))


def defer() -> None:
    """Remember the first SIGINT or SIGTERM instead of acting on it (see the module doc)."""
    _pending.clear()
    for sig in _STOPS:
        signal.signal(sig, _remember)


def pending() -> signal.Signals | None:
    """The stop request that came during start-up, if one did."""
    return _pending[0] if _pending else None


def restore() -> None:
    """Python's own handling again (Ctrl-C raises KeyboardInterrupt, SIGTERM ends)."""
    _pending.clear()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
