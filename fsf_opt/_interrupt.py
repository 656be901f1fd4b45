"""Prompt, clean stops on SIGINT (Ctrl-C) and SIGTERM, even inside IPOPT.

CasADi calls Python callbacks from C++ and turns any exception raised in them,
``KeyboardInterrupt`` included, into a failed solve (or, while a solver is being
built, a ``RuntimeError``).  So the CLI installs :func:`stop_handlers`: a first SIGINT
or SIGTERM sets a flag and, unless a CasADi solver is being built or run in this thread
(:func:`inside_solver`), raises ``KeyboardInterrupt`` (:class:`Terminated` for SIGTERM)
at once.  Inside the solver the iteration callback sees the flag (:func:`requested`)
and asks IPOPT to stop (``User_Requested_Stop``); leaving :func:`inside_solver` then
raises the interrupt (:func:`raise_if_requested`).  Worker threads check the same flag.

Before a command starts (while the CLI imports its modules and parses the arguments)
nothing can have been written, so :func:`exit_at_once` makes either signal end the
process there and then with the one-line message of :func:`stop_status`.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["Terminated", "exit_at_once", "ignore_stops", "inside_solver", "raise_if_requested",
           "requested", "stop_handlers", "stop_status"]

_state = {"requested": False, "signum": signal.SIGINT}
_local = threading.local()
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that the same clean-up runs (exit status 143)."""


def requested() -> bool:
    """Whether a SIGINT or SIGTERM arrived since :func:`stop_handlers` was installed."""
    return _state["requested"]


def _stop() -> KeyboardInterrupt:
    return Terminated() if _state["signum"] == signal.SIGTERM else KeyboardInterrupt()


def raise_if_requested() -> None:
    """Raise ``KeyboardInterrupt`` (:class:`Terminated` after SIGTERM) if a signal arrived."""
    if _state["requested"]:
        raise _stop()


def stop_status(exc: BaseException | None = None) -> tuple[int, str]:
    """``(exit status, one-line message)`` of a stop by ``exc`` (or by the last signal).

    ``130`` after SIGINT, ``143`` after SIGTERM (``128 +`` the signal number).
    """
    term = isinstance(exc, Terminated) or (exc is None and _state["signum"] == signal.SIGTERM)
    if term:
        return 128 + signal.SIGTERM, "fsf-opt: terminated; nothing was written"
    return 128 + signal.SIGINT, "fsf-opt: interrupted; nothing was written"


@contextmanager
def inside_solver() -> Iterator[None]:
    """Mark the current thread as building or running a C++ solver that swallows
    exceptions; on leaving, raise the interrupt if a signal arrived meanwhile (it then
    replaces whatever the solver raised on account of it)."""
    depth = getattr(_local, "depth", 0)
    _local.depth = depth + 1
    try:
        yield
    finally:
        _local.depth = depth
        raise_if_requested()


def _handler(signum, frame) -> None:
    if not _state["requested"]:
        _state["signum"] = signum
    _state["requested"] = True
    if getattr(_local, "depth", 0) == 0:
        raise _stop()


@contextmanager
def stop_handlers() -> Iterator[None]:
    """Install the SIGINT and SIGTERM handlers for the duration (main thread only; else a
    no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["requested"], _state["signum"] = False, signal.SIGINT
    previous = {s: signal.signal(s, _handler) for s in _SIGNALS}
    interrupted = False
    try:
        yield
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        # after an interrupt the flag stays set: the worker threads of a sweep, still
        # running (joined at exit), must see it and stop instead of finishing every
        # queued subset (it was reset here, and Ctrl-C took 10-30 s during a sweep)
        if not interrupted:
            _state["requested"] = False


sigint_handler = stop_handlers  # the former name


def _exit_now(signum, frame) -> None:
    _state["signum"] = signum
    status, message = stop_status()
    try:
        print(message, file=sys.stderr, flush=True)
    finally:
        os._exit(status)


def exit_at_once() -> None:
    """Make SIGINT and SIGTERM end the process at once with :func:`stop_status` (for the
    start of the CLI, before anything is written; main thread only)."""
    if threading.current_thread() is threading.main_thread():
        for s in _SIGNALS:
            signal.signal(s, _exit_now)


def ignore_stops() -> None:
    """Ignore SIGINT and SIGTERM (the CLI's last instructions, once its result is out)."""
    if threading.current_thread() is threading.main_thread():
        for s in _SIGNALS:
            signal.signal(s, signal.SIG_IGN)
