"""The finite-element structure ``M w'' + C w' + K_V D^b w + K w = D u`` (thesis Eq 50, 68).

A :class:`Structure` is the first stage of the pipeline
``Structure -> FractionalSystem -> Design -> Certificate``.  It is validated at
construction: ``M`` symmetric positive definite, ``K`` symmetric positive
semidefinite, ``C`` and ``K_V`` symmetric positive semidefinite, the actuator
map ``D`` of shape ``(N, m)``, unique DOF labels; at most
:data:`~fsf_opt.model.limits.MAX_DOFS` DOFs and actuators, entries within
:data:`~fsf_opt.model.limits.MAX_ENTRY`, labels within
:data:`~fsf_opt.model.limits.MAX_LABEL_LENGTH` characters.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import (
    as_matrix,
    check_positive_definite,
    check_positive_semidefinite,
    check_square,
    check_symmetric,
)
from fsf_opt.model.labels import check_label_lengths
from fsf_opt.model.limits import check_dofs, check_entries
from fsf_opt.model.orders import parse_order


@dataclass(frozen=True, kw_only=True)
class Structure:
    """Validated finite-element model of a controlled structure.

    Parameters
    ----------
    M, K
        Mass and (elastic) stiffness matrices, ``(N, N)``.
    D
        Actuator map, ``(N, m)``: column ``j`` is the force pattern of actuator ``j``
        (thesis Eq 50, the product ``[D]{u}``).
    C
        Viscous damping, ``(N, N)``; zeros when omitted (the thesis models are
        undamped).
    K_V, b
        Visco-stiffness matrix and its fractional order ``0 < b < 2`` (thesis Eq 68,
        three-parameter model Eq 20).  Either both or neither.
    dof_labels
        One unique label per DOF, e.g. ``("y1", "th1", ...)``.
    actuator_labels
        One label per actuator column of ``D``.
    name
        Free text used in reports.
    """

    M: np.ndarray
    K: np.ndarray
    D: np.ndarray
    C: np.ndarray | None = None
    K_V: np.ndarray | None = None
    b: Fraction | None = None
    dof_labels: tuple[str, ...] = ()
    actuator_labels: tuple[str, ...] = ()
    name: str = ""
    _index: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        M = as_matrix(self.M, "M")
        N = check_square(M, "M")
        if N == 0:
            raise InputError("`M` must have at least one DOF")
        check_dofs(N, f"`M` has {N} rows", error=InputError)
        check_entries(M, "`M`", error=InputError)
        M = check_symmetric(M, "M")
        check_positive_definite(M, "M")
        K = as_matrix(self.K, "K", shape=(N, N))
        check_entries(K, "`K`", error=InputError)
        K = check_symmetric(K, "K")
        check_positive_semidefinite(K, "K")
        D = np.array(self.D, dtype=float)
        if D.ndim == 1:
            D = D.reshape(N, -1) if D.size == N else D
        D = as_matrix(D, "D")
        if D.shape[0] != N or D.shape[1] < 1:
            raise InputError(f"`D` must have shape (N, m) = ({N}, m >= 1); got {D.shape}")
        check_dofs(D.shape[1], f"`D` has {D.shape[1]} columns (actuators)", error=InputError)
        check_entries(D, "`D`", error=InputError)
        C = np.zeros((N, N)) if self.C is None else as_matrix(self.C, "C", shape=(N, N))
        check_entries(C, "`C`", error=InputError)
        C = check_symmetric(C, "C")
        check_positive_semidefinite(C, "C")
        if (self.K_V is None) != (self.b is None):
            raise InputError("`K_V` and `b` go together: give both (viscoelastic) or neither")
        K_V = None
        b = None
        if self.K_V is not None:
            K_V = as_matrix(self.K_V, "K_V", shape=(N, N))
            check_entries(K_V, "`K_V`", error=InputError)
            K_V = check_symmetric(K_V, "K_V")
            check_positive_semidefinite(K_V, "K_V")
            b = parse_order(self.b, name="b")
            if not 0 < b < 2:
                raise InputError(f"`b` (viscoelastic order) must lie in (0, 2); got {b}")
        labels = tuple(str(x) for x in self.dof_labels) or tuple(f"w{i + 1}" for i in range(N))
        if len(labels) != N:
            raise InputError(f"`dof_labels` must have {N} entries; got {len(labels)}")
        check_label_lengths(labels, "`dof_labels`", error=InputError)
        if len(set(labels)) != N:
            dup = sorted({x for x in labels if labels.count(x) > 1})
            raise InputError(f"`dof_labels` must be unique; repeated: {dup}")
        m = D.shape[1]
        act = tuple(str(x) for x in self.actuator_labels) or tuple(f"u{j + 1}" for j in range(m))
        if len(act) != m:
            raise InputError(f"`actuator_labels` must have {m} entries; got {len(act)}")
        check_label_lengths(act, "`actuator_labels`", error=InputError)
        for attr, val in (("M", M), ("K", K), ("D", D), ("C", C), ("K_V", K_V), ("b", b),
                          ("dof_labels", labels), ("actuator_labels", act)):
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, attr, val)
        object.__setattr__(self, "_index", {lab: i for i, lab in enumerate(labels)})

    def _evolve(self, **changes) -> Structure:
        """A copy with ``changes`` applied **without** re-validation: only for fields that
        are valid by construction (a new name; a damping matrix built symmetric and
        positive semidefinite from checked ones).  Saves the symmetry and Cholesky checks
        of ``N x N`` matrices (seconds at thousands of DOFs)."""
        new = object.__new__(Structure)
        new.__dict__.update(self.__dict__)
        for attr, val in changes.items():
            if attr not in self.__dict__ or attr.startswith("_"):
                raise TypeError(f"Structure has no field {attr!r}")
            if isinstance(val, np.ndarray):
                val = np.array(val, dtype=float)
                val.setflags(write=False)
            object.__setattr__(new, attr, val)
        return new

    @property
    def n_dof(self) -> int:
        """Number of DOFs ``N``."""
        return self.M.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of actuators ``m``."""
        return self.D.shape[1]

    @property
    def is_viscoelastic(self) -> bool:
        """Whether the model has a ``K_V D^b`` term."""
        return self.K_V is not None and bool(np.any(self.K_V))

    def dof_index(self, label: str) -> int:
        """Index of the DOF called ``label``.

        Raises
        ------
        InputError
            If no DOF has that label.
        """
        try:
            return self._index[str(label)]
        except KeyError:
            shown = ", ".join(self.dof_labels[:12]) + (" ..." if self.n_dof > 12 else "")
            raise InputError(f"unknown DOF label {label!r}; known labels: {shown}") from None

    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies ``sqrt(eig(K, M))`` in rad/s, ascending."""
        from scipy.linalg import eigh

        lam = eigh(self.K, self.M, eigvals_only=True)
        return np.sqrt(np.clip(lam, 0.0, None))

    def permuted(self, perm: list[int] | np.ndarray) -> Structure:
        """The same structure with DOFs reordered: new DOF ``i`` is old DOF ``perm[i]``."""
        p = np.asarray(perm, dtype=int)
        if sorted(p.tolist()) != list(range(self.n_dof)):
            raise InputError(f"`perm` must be a permutation of 0..{self.n_dof - 1}")
        ix = np.ix_(p, p)
        return Structure(
            M=self.M[ix], K=self.K[ix], D=self.D[p], C=self.C[ix],
            K_V=None if self.K_V is None else self.K_V[ix], b=self.b,
            dof_labels=tuple(self.dof_labels[i] for i in p),
            actuator_labels=self.actuator_labels, name=self.name,
        )
