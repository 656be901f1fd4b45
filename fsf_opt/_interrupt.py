"""Prompt, clean stops on SIGINT (Ctrl-C), even inside IPOPT.

CasADi calls Python callbacks from C++ and turns any exception raised in them,
``KeyboardInterrupt`` included, into a failed solve that the optimiser then treats
as an ordinary status.  So the CLI installs :func:`sigint_handler`: a first SIGINT
sets a flag and, unless an IPOPT solve is running in this thread
(:func:`inside_solver`), raises ``KeyboardInterrupt`` at once.  During a solve the
iteration callback sees the flag (:func:`requested`) and asks IPOPT to stop
(``User_Requested_Stop``); the runner then raises ``KeyboardInterrupt``
(:func:`raise_if_requested`).  Worker threads check the same flag.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_state = {"requested": False}
_local = threading.local()


def requested() -> bool:
    """Whether a SIGINT arrived since :func:`sigint_handler` was installed."""
    return _state["requested"]


def raise_if_requested() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived."""
    if _state["requested"]:
        raise KeyboardInterrupt


@contextmanager
def inside_solver() -> Iterator[None]:
    """Mark the current thread as running a C++ solver that swallows exceptions."""
    depth = getattr(_local, "depth", 0)
    _local.depth = depth + 1
    try:
        yield
    finally:
        _local.depth = depth
    raise_if_requested()


def _handler(signum, frame) -> None:
    _state["requested"] = True
    if getattr(_local, "depth", 0) == 0:
        raise KeyboardInterrupt


@contextmanager
def sigint_handler() -> Iterator[None]:
    """Install the SIGINT handler for the duration (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["requested"] = False
    previous = signal.signal(signal.SIGINT, _handler)
    interrupted = False
    try:
        yield
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        signal.signal(signal.SIGINT, previous)
        # after an interrupt the flag stays set: the worker threads of a sweep, still
        # running (joined at exit), must see it and stop instead of finishing every
        # queued subset (it was reset here, and Ctrl-C took 10-30 s during a sweep)
        if not interrupted:
            _state["requested"] = False
