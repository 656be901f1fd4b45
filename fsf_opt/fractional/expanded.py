"""The commensurate expanded system ``D^g z = A z + B u`` (thesis Eq 25-37, 70-73).

With base order ``g = 1/m`` the expanded state is (thesis Eq 35, docs/thesis-notes.md)

    z = [D^{2-g} w, D^{2-2g} w, ..., D^{g} w, w]        (2m blocks of N)

and the first-order commensurate form is ``D^g z_j = z_{j-1}`` for ``j >= 1``,
``D^g z_0 = D^2 w = M^-1 (D u - C D^1 w - K_V D^b w - K w)``.  Its eigenvalues are
those of the thesis pencil ``lambda M~ + K~`` (Eq 37).  Block ``j`` holds
``D^{(2m-1-j)/m} w``, so a channel ``(dof, k/m)`` is a row of block ``2m-1-k``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import as_matrix, check_square
from fsf_opt.model.orders import base_denominator, format_order, parse_order
from fsf_opt.model.structure import Structure


@dataclass(frozen=True)
class Channel:
    """A fractional channel: the derivative of order ``order`` of DOF ``dof``."""

    dof: str
    order: Fraction

    def __post_init__(self) -> None:
        object.__setattr__(self, "order", parse_order(self.order, name="channel order"))
        object.__setattr__(self, "dof", str(self.dof))

    def to_dict(self) -> dict[str, str]:
        """JSON form ``{"dof": ..., "order": "p/q"}`` (docs/conventions.md)."""
        return {"dof": self.dof, "order": format_order(self.order)}

    def __str__(self) -> str:
        return f"D^{format_order(self.order)} {self.dof}"


def channels_from(spec: Sequence[object]) -> tuple[Channel, ...]:
    """Build channels from ``Channel``, ``(dof, order)`` pairs or ``{"dof", "order"}`` dicts."""
    out = []
    for i, item in enumerate(spec):
        if isinstance(item, Channel):
            out.append(item)
        elif isinstance(item, dict):
            if set(item) != {"dof", "order"}:
                raise InputError(f"channel {i} must have keys 'dof' and 'order'; got "
                                 f"{sorted(item)}")
            out.append(Channel(item["dof"], item["order"]))
        elif isinstance(item, list | tuple) and len(item) == 2:
            out.append(Channel(item[0], item[1]))
        else:
            raise InputError(f"channel {i} must be (dof, order); got {item!r}")
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class FractionalSystem:
    """``D^(1/m) z = A z + B u`` for a structure, with its block layout.

    Attributes
    ----------
    A, B
        System and input matrices, ``(2 m N, 2 m N)`` and ``(2 m N, n_inputs)``.
    m
        Base-order denominator: ``g = 1/m``.
    N
        DOFs of the structure.
    dof_labels
        Labels of the DOFs, in block order.
    """

    A: np.ndarray
    B: np.ndarray
    m: int
    N: int
    dof_labels: tuple[str, ...]

    @property
    def g(self) -> Fraction:
        """The base order ``1/m``."""
        return Fraction(1, self.m)

    @property
    def size(self) -> int:
        """State dimension ``2 m N``."""
        return self.A.shape[0]

    def block(self, order: Fraction | str | float) -> int:
        """Index of the block of ``z`` holding ``D^order w``.

        Raises
        ------
        InputError
            If ``order`` is not a multiple of ``1/m`` in ``[0, 2)``.
        """
        o = parse_order(order)
        k = o * self.m
        if k.denominator != 1 or not 0 <= k < 2 * self.m:
            raise InputError(f"channel order {o} is not on the base grid {{0, 1/{self.m}, ..., "
                             f"{format_order(Fraction(2 * self.m - 1, self.m))}}}")
        return 2 * self.m - 1 - int(k)

    def row(self, dof: int, order: Fraction | str | float) -> int:
        """Row of ``z`` holding ``D^order w[dof]``."""
        return self.block(order) * self.N + dof

    def dof_index(self, label: str) -> int:
        """Index of a DOF by label (``InputError`` if unknown)."""
        try:
            return self.dof_labels.index(str(label))
        except ValueError:
            raise InputError(f"unknown DOF label {label!r}") from None

    def rows(self, channels: Sequence[Channel]) -> np.ndarray:
        """Rows of ``z`` for each channel."""
        return np.array([self.row(self.dof_index(c.dof), c.order) for c in channels], dtype=int)

    def output_matrix(self, channels: Sequence[Channel]) -> np.ndarray:
        """``C_y`` with ``y = C_y z`` for the given channels."""
        C = np.zeros((len(channels), self.size))
        C[np.arange(len(channels)), self.rows(channels)] = 1.0
        return C

    def state_rows(self) -> np.ndarray:
        """Rows of the traditional state ``x = [w; w']`` (thesis Eq 43, 51)."""
        w = self.block(0) * self.N + np.arange(self.N)
        v = self.block(1) * self.N + np.arange(self.N)
        return np.concatenate([w, v])

    def closed(self, gain: np.ndarray, channels: Sequence[Channel]) -> np.ndarray:
        """The ideal closed loop ``A - B G* C_y`` for ``u = -G* y`` (docs/conventions.md)."""
        G = as_matrix(gain, "gain", shape=(self.B.shape[1], len(channels)))
        return self.A - self.B @ G @ self.output_matrix(channels)


def expand_matrices(
    M: np.ndarray,
    K: np.ndarray,
    *,
    C: np.ndarray | None = None,
    K_V: np.ndarray | None = None,
    b: Fraction | None = None,
    D: np.ndarray | None = None,
    n: int = 2,
    dof_labels: Sequence[str] | None = None,
    extra_orders: Sequence[Fraction] = (),
) -> FractionalSystem:
    """Expanded system of ``M w'' + C w' + K_V D^b w + K w = D u`` with base ``1/m``.

    ``m`` is the smallest multiple of ``n`` that makes ``b`` and every order in
    ``extra_orders`` a multiple of ``1/m`` (thesis Eq 70: ``gamma = 1/m``).  ``C``
    and ``K`` need not be symmetric here (the equivalent ``C*``, ``K*`` of Eq 79-80
    are not), which is why this takes bare matrices; :func:`expand` takes a
    validated :class:`Structure`.
    """
    M = as_matrix(M, "M")
    N = check_square(M, "M")
    K = as_matrix(K, "K", shape=(N, N))
    C = np.zeros((N, N)) if C is None else as_matrix(C, "C", shape=(N, N))
    D = np.zeros((N, 0)) if D is None else as_matrix(D, "D")
    if D.shape[0] != N:
        raise InputError(f"`D` must have {N} rows; got shape {D.shape}")
    orders = [parse_order(o) for o in extra_orders]
    if K_V is not None:
        if b is None:
            raise InputError("`b` is required with `K_V`")
        K_V = as_matrix(K_V, "K_V", shape=(N, N))
        b = parse_order(b, name="b")
        orders.append(b)
    m = base_denominator(n, orders)
    nb = 2 * m
    Minv = np.linalg.solve(M, np.eye(N))
    A = np.zeros((nb * N, nb * N))
    for j in range(1, nb):
        A[j * N:(j + 1) * N, (j - 1) * N:j * N] = np.eye(N)

    def col(order: Fraction) -> slice:
        j = nb - 1 - int(order * m)
        return slice(j * N, (j + 1) * N)

    top = slice(0, N)
    A[top, col(Fraction(0))] -= Minv @ K
    A[top, col(Fraction(1))] -= Minv @ C
    if K_V is not None:
        A[top, col(b)] -= Minv @ K_V
    B = np.zeros((nb * N, D.shape[1]))
    B[top] = Minv @ D
    labels = tuple(dof_labels) if dof_labels is not None else tuple(f"w{i + 1}" for i in range(N))
    for arr in (A, B):
        arr.setflags(write=False)
    return FractionalSystem(A=A, B=B, m=m, N=N, dof_labels=labels)


def expand(structure: Structure, n: int = 2, *,
           extra_orders: Sequence[Fraction] = ()) -> FractionalSystem:
    """Expanded fractional system of a structure (thesis Eq 32-36, 71-73)."""
    return expand_matrices(structure.M, structure.K, C=structure.C, K_V=structure.K_V,
                           b=structure.b, D=structure.D, n=n,
                           dof_labels=structure.dof_labels, extra_orders=extra_orders)
