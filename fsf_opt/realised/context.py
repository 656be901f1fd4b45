"""What a design run builds from its problem, built once and handed to every stage.

Every stage of a design (selection, NLP, full-model check, realisation variants,
certificate, report) holds the same :class:`~fsf_opt.model.problem.Problem` object, and
each needs the realised plant in modal coordinates, its weights, the LQR solution of the
plant and the realised loops of a few channel sets.  :func:`context` gives the one
:class:`DesignContext` of a problem object, which builds each of those on first use and
keeps it: the plant is built once per problem object, the CARE is solved once, a loop
once per channel set and an index once per channel set and gain.  A problem that differs
from another only in the realisation of the channel filters (:func:`derive`: a
realisation variant, the screening realisation) shares that problem's plant and CARE when
the plant does not depend on them (no viscoelastic term); otherwise each distinct
realisation builds its own.

The contexts are the one registry of per-problem values in the package, with one
eviction rule: a context lives exactly as long as its problem object (it holds the
problem by a weak reference and is dropped when the problem is collected).  Only the
realised loops, the one large item kept per channel set, are further bounded, by
:data:`LOOP_BYTES` over all contexts (least recently used dropped, rebuilt on demand).
Higher layers keep what they derive from a problem there too
(:meth:`DesignContext.remember`: the screening realisation, the LQR of a truncated
plant, the ideal loops).

The plant, the weights, the LQR solution and the loops are read-only (their arrays are
not writeable), so a stage cannot change what the next one sees.
"""

from __future__ import annotations

import dataclasses
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fsf_opt._validate import check_gain
from fsf_opt.model.problem import Problem, initial_covariance
from fsf_opt.realised.performance import ClosedLoopCost, closed_loop_cost
from fsf_opt.realised.plant import Plant, realised_plant

__all__ = ["DesignContext", "RealisedLoop", "build_loop", "context", "derive",
           "solve_plant_lqr"]

#: Bytes of realised loops kept over all contexts (the most recently used ones; a loop of a
#: large plant is three dense ``n x n`` matrices, 24 MB at 1000 states).
LOOP_BYTES = 256 * 2**20


@dataclass(frozen=True, kw_only=True)
class RealisedLoop:
    """Augmented plant ``[x; xf]`` with output ``y`` (one row per channel)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    X0: np.ndarray
    R: np.ndarray
    plant: Plant

    def closed(self, gain: np.ndarray) -> np.ndarray:
        """``A - B G* C`` for ``u = -G* y``."""
        return self.A - self.B @ gain @ self.C


def _frozen(*arrays: np.ndarray) -> None:
    for arr in arrays:
        arr.setflags(write=False)


class DesignContext:
    """The realised plant, its weights, its LQR solution and its loops of one problem.

    Build one with :func:`context` (never directly: two contexts of one problem would
    build everything twice).  Each value is built on first use, under a lock (the
    threads of a sweep share the context), and kept.

    Parameters
    ----------
    problem : Problem
        Held by a weak reference.
    """

    def __init__(self, problem: Problem) -> None:
        self._problem = weakref.ref(problem)
        self._lock = threading.RLock()
        self._values: dict[Any, Any] = {}
        self._loops: dict[tuple, RealisedLoop] = {}
        self._building: dict[tuple, threading.Lock] = {}
        self._source: weakref.ref | None = None  # the context it shares its plant with

    @property
    def problem(self) -> Problem:
        """The problem (alive while anyone uses its context)."""
        p = self._problem()
        if p is None:  # pragma: no cover - the registry drops a context with its problem
            raise RuntimeError("the problem of this design context is gone")
        return p

    def remember(self, key: Any, build: Callable[[], Any]) -> Any:
        """The value kept under ``key``, built by ``build()`` the first time (one build per
        key; a thread asking for a key being built waits for it, others go on)."""
        return self._once(self._values, key, build)

    def _once(self, store: dict, key: Any, build: Callable[[], Any]) -> Any:
        with self._lock:
            if key in store:
                return store[key]
            building = self._building.setdefault((id(store), key), threading.Lock())
        with building:
            with self._lock:
                if key in store:
                    return store[key]
            value = build()
            with self._lock:
                store[key] = value
                self._building.pop((id(store), key), None)
            return value

    def _plant_value(self, name: str, build: Callable[[], Any]) -> Any:
        """A value that depends on the plant only: the source context's (:func:`derive`)
        while its problem is alive, else built here."""
        def get():
            src = self._source() if self._source is not None else None
            if src is not None and src._problem() is not None:
                return getattr(src, name)
            return build()
        return self.remember(name, get)

    @property
    def plant(self) -> Plant:
        """:func:`~fsf_opt.realised.plant.realised_plant` of the problem (read-only)."""
        def build():
            pl = realised_plant(self.problem)
            _frozen(pl.A, pl.B, pl.T, pl.T_inv)
            return pl
        return self._plant_value("plant", build)

    @property
    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Q, X0)`` of the problem in plant coordinates (read-only)."""
        def build():
            pl, p = self.plant, self.problem
            Q, X0 = pl.weight(p.Q), pl.covariance(initial_covariance(p))
            _frozen(Q, X0)
            return Q, X0
        return self._plant_value("weights", build)

    @property
    def lqr(self):
        """The plant's full-state LQR solution (:func:`solve_plant_lqr`; ``S``, ``K``
        read-only)."""
        def build():
            cost = solve_plant_lqr(self.problem, self.plant, *self.weights)
            _frozen(*(a for a in (cost.S, cost.K) if isinstance(a, np.ndarray)))
            return cost
        return self._plant_value("lqr", build)

    def loop(self, channels: Sequence) -> RealisedLoop:
        """The realised loop of ``channels`` (:func:`build_loop`); the most recently used
        loops of all contexts are kept up to :data:`LOOP_BYTES` (at least one)."""
        key = tuple(channels)
        loop = self._once(self._loops, key, lambda: build_loop(
            self.problem, self.plant, key, *self.weights))
        _keep_loop(self, key, loop)
        return loop

    def index(self, channels: Sequence, gain) -> ClosedLoopCost:
        """:func:`~fsf_opt.realised.performance.closed_loop_cost` of the realised loop of
        ``channels`` under ``u = -gain y``, computed once per channel set and gain (the
        polish's full-model check and the design's objective are one solve); the kept
        result has ``P = A_cl = None``."""
        key = tuple(channels)
        loop = self.loop(key)
        G = np.ascontiguousarray(check_gain(gain, loop.B.shape[1], loop.C.shape[0]))

        def solve():
            cost = closed_loop_cost(loop.A, loop.B, loop.C, G, loop.Q, loop.R, loop.X0)
            return dataclasses.replace(cost, P=None, A_cl=None)
        return self.remember(("index", key, G.shape, G.tobytes()), solve)


def _nbytes(loop: RealisedLoop) -> int:
    return sum(a.nbytes for a in (loop.A, loop.B, loop.C, loop.Q, loop.X0))


#: The loops kept, least recently used first: ``(id(context), channels) -> (weak
#: reference to the context, bytes)``.
_KEPT_LOOPS: OrderedDict[tuple, tuple[weakref.ref, int]] = OrderedDict()
_LOOPS_LOCK = threading.Lock()


def _keep_loop(ctx: DesignContext, key: tuple, loop: RealisedLoop) -> None:
    """Mark ``loop`` as the most recently used and drop the least recently used loops
    (of any context) beyond :data:`LOOP_BYTES`."""
    with _LOOPS_LOCK:
        for k in [k for k, (ref, _) in _KEPT_LOOPS.items() if ref() is None]:
            del _KEPT_LOOPS[k]
        _KEPT_LOOPS[(id(ctx), key)] = (weakref.ref(ctx), _nbytes(loop))
        _KEPT_LOOPS.move_to_end((id(ctx), key))
        total = sum(n for _, n in _KEPT_LOOPS.values())
        while len(_KEPT_LOOPS) > 1 and total > LOOP_BYTES:
            (_, k), (ref, n) = _KEPT_LOOPS.popitem(last=False)
            total -= n
            owner = ref()
            if owner is not None:
                with owner._lock:
                    owner._loops.pop(k, None)


_REGISTRY: dict[int, DesignContext] = {}
#: Re-entrant: a garbage collection inside :func:`context` (any allocation may run one)
#: can call the finalizer :func:`_drop` of another problem in the same thread while the
#: lock is held; with a plain lock that thread waited for itself (a hang seen in CI).
_REGISTRY_LOCK = threading.RLock()


def context(problem: Problem) -> DesignContext:
    """The one :class:`DesignContext` of ``problem`` (made on first use; it is dropped
    when the problem object is)."""
    with _REGISTRY_LOCK:
        hit = _REGISTRY.get(id(problem))
        if hit is not None and hit._problem() is problem:
            return hit
        ctx = DesignContext(problem)
        _REGISTRY[id(problem)] = ctx
        weakref.finalize(problem, _drop, id(problem), ctx)
        return ctx


def _drop(key: int, ctx: DesignContext) -> None:
    with _REGISTRY_LOCK:
        if _REGISTRY.get(key) is ctx:
            del _REGISTRY[key]


def derive(parent: Problem, child: Problem) -> Problem:
    """Record that ``child`` is ``parent`` with another realisation of the channel filters
    (band, sections, roll-off) and return it.

    Without a viscoelastic term the realised plant does not depend on the realisation, so
    when the structure and the weights are the very objects of ``parent`` the child's
    context takes the parent's plant, weights and LQR solution instead of building and
    solving them again (while the parent is alive; else it builds its own).
    """
    same = (child is not parent and child.structure is parent.structure
            and not parent.structure.is_viscoelastic and child.Q is parent.Q
            and child.R is parent.R and child.X0_spec is parent.X0_spec)
    if same:
        kid, src = context(child), context(parent)
        with kid._lock:
            if not kid._values:
                kid._source = weakref.ref(src)  # weak: a parent may keep the child
    return child


def build_loop(problem: Problem, plant: Plant, channels: Sequence, Q: np.ndarray,
               X0: np.ndarray) -> RealisedLoop:
    """The realised plant augmented with the filters of ``channels`` (read-only arrays);
    ``Q``, ``X0`` are the problem's weights in plant coordinates."""
    from fsf_opt.realised.realisation import realise_channels

    Cd, Cv = plant.measurement_rows(problem, channels)
    aug = realise_channels(plant.A, plant.B, Cd, Cv, [float(c.order) for c in channels],
                           band=problem.band, sections=problem.sections,
                           rolloff=getattr(problem, "rolloff", None))
    loop = RealisedLoop(A=np.array(aug.A), B=np.array(aug.B), C=np.array(aug.C),
                        Q=aug.embed(Q, "Q"), X0=aug.embed(X0, "X0"), R=problem.R,
                        plant=plant)
    _frozen(loop.A, loop.B, loop.C, loop.Q, loop.X0)
    return loop


def solve_plant_lqr(problem: Problem, plant: Plant, Q: np.ndarray, X0: np.ndarray):
    """Full-state LQR (:class:`~fsf_opt.realised.lqr_cost.LqrCost`) of the realised plant.

    From :data:`~fsf_opt.realised.lqr_store.STORE_STATES` modal plant states on, the
    solution is also kept across runs by :mod:`fsf_opt.realised.lqr_store` (named by a
    digest of the model as read, :func:`~fsf_opt.realised.lqr_store.problem_key`), and a
    stored one is used only after its check (:func:`~fsf_opt.realised.lqr_store.check`)
    has recomputed ``J_lqr`` and its bound from it.
    """
    from fsf_opt.realised import lqr_store

    key = None
    # modal states (a disturbance index: the store's key includes the load)
    if 2 * problem.structure.n_dof >= lqr_store.STORE_STATES:
        key = lqr_store.problem_key(problem)
        cost = lqr_store.lookup(key, plant.A, plant.B, Q, problem.R, X0)
        if cost is not None:
            return cost
    cost = _solve_lqr(plant, Q, problem.R, X0)
    if key is not None:
        lqr_store.remember(key, cost, meta={"problem": problem.name, "states": plant.n})
    return cost


def _solve_lqr(plant: Plant, Q, R, X0):
    """The modal bracket (:func:`_modal_lqr`) where it applies, else the full CARE."""
    from fsf_opt.realised.lqr_cost import lqr_cost
    from fsf_opt.thesis.lqr import newton_start

    cost = _modal_lqr(plant, Q, R, X0)
    if cost is None:
        cost = lqr_cost(plant.A, plant.B, Q, R, X0,
                        G0=newton_start(plant.A, plant.B, plant.N, Q=Q, R=R))
    return cost


def _modal_lqr(plant: Plant, Q, R, X0):
    """From :data:`~fsf_opt.realised.lqr_modal.MODAL_LQR_STATES` plant states on (no
    viscoelastic states): the rigorous bracket of :mod:`fsf_opt.realised.lqr_modal`, as an
    ``LqrCost`` with ``J`` its lower end and ``J_error`` its width; ``None`` when it does
    not apply (then the full CARE is solved)."""
    from fsf_opt.realised.lqr_cost import LqrCost
    from fsf_opt.realised.lqr_modal import MODAL_LQR_STATES, modal_lqr_bracket

    if plant.n < MODAL_LQR_STATES or plant.n_visco or plant.n_shaping:
        return None
    try:
        b = modal_lqr_bracket(plant.A, plant.B, Q, np.atleast_2d(R), X0, plant.N)
    except ValueError:
        return None
    K = np.linalg.solve(np.atleast_2d(R), plant.B.T @ b["S"])
    return LqrCost(J=b["J_low"], S=b["S"], K=K, max_real_eig=np.nan,
                   residual=b["rounds"][-1]["mu_lo"], J_error=b["J_up"] - b["J_low"],
                   bracket={k: v for k, v in b.items() if k != "S"})
