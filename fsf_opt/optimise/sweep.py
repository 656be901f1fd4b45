"""Parallel sweeps on Dask: channel-subset enumeration, Monte-Carlo robustness.

:func:`run_sweep` maps a function over independent tasks.  The default needs no
set-up: Dask's local threaded scheduler in this process (numpy and LAPACK release
the GIL).  ``scheduler="serial"`` runs a plain loop; an address such as
``"tcp://10.0.0.5:8786"`` connects a ``distributed.Client`` to an existing
cluster.  Each task carries everything it needs (including its own random seed,
spawned from one :class:`numpy.random.SeedSequence`), so the results do not depend
on the scheduler or on the order in which tasks finish: a Dask sweep returns the
same list as the serial run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from fsf_opt._errors import InputError

LOCAL_SCHEDULERS = ("serial", "threads", "processes", "synchronous")


def task_seeds(seed: int, count: int) -> list[int]:
    """``count`` independent 63-bit seeds spawned from ``seed`` (order-stable)."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"`seed` must be a non-negative integer; got {seed!r}")
    children = np.random.SeedSequence(int(seed)).spawn(count)
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in children]


def connect(address: str, timeout: float):
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - distributed is a declared dependency
        raise InputError("`--scheduler ADDRESS` needs the `distributed` package "
                         "(pip install 'dask[distributed]')") from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = " ".join(str(exc).split())[:160]
        raise InputError(f"cannot connect to the Dask scheduler at {address!r}: {msg}; check "
                         "the address (tcp://HOST:PORT) or omit --scheduler for the local "
                         "default") from None


def run_sweep(func: Callable[[Any], Any], tasks: Sequence[Any], *,
              scheduler: str | None = None, progress: Callable[[int, int], None] | None = None,
              connect_timeout: float = 5.0) -> list[Any]:
    """``[func(t) for t in tasks]``, evaluated on Dask.

    Parameters
    ----------
    func
        A pure function of one task (picklable for ``processes`` or a cluster).
    tasks
        The tasks; results come back in this order.
    scheduler
        ``None`` or ``"threads"`` (default, local threads), ``"processes"``,
        ``"synchronous"``, ``"serial"`` (no Dask), or the address of a running
        ``distributed`` scheduler.
    progress
        Called as ``progress(done, total)`` as tasks complete.

    Raises
    ------
    InputError
        For a scheduler address that cannot be reached (one-line message).
    """
    tasks = list(tasks)
    total = len(tasks)
    scheduler = scheduler or "threads"
    if scheduler == "serial":
        out = []
        for i, t in enumerate(tasks):
            out.append(func(t))
            if progress:
                progress(i + 1, total)
        return out
    if scheduler in LOCAL_SCHEDULERS:
        import dask

        if progress is None:
            return list(dask.compute(*[dask.delayed(func)(t) for t in tasks],
                                     scheduler=scheduler))
        from dask.callbacks import Callback

        done = [0]

        class _Progress(Callback):
            def _posttask(self, key, result, dsk, state, worker_id):
                done[0] += 1  # one graph task per sweep task
                progress(min(done[0], total), total)

        with _Progress():
            return list(dask.compute(*[dask.delayed(func)(t) for t in tasks],
                                     scheduler=scheduler))
    if "://" not in scheduler and ":" not in scheduler:
        raise InputError(f"`scheduler` must be one of {', '.join(LOCAL_SCHEDULERS)} or a "
                         f"Dask scheduler address such as tcp://HOST:8786; got {scheduler!r}")
    client = connect(scheduler, connect_timeout)
    try:
        futures = client.map(func, tasks, pure=False)
        results = []
        try:
            for i, f in enumerate(futures):
                results.append(f.result())
                if progress:
                    progress(i + 1, total)
        except KeyboardInterrupt:  # Ctrl-C: nothing keeps running on the cluster
            client.cancel(futures)
            raise
        return results
    finally:
        client.close()
