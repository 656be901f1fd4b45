"""A beam-like loop over its parameter box as a modal plant plus low-rank terms.

The frequency-domain box proof of :mod:`verification.lowrank._lowrank_proof` applies when the
uncertain model has this structure (``q_E``, ``q_R`` the relative stiffness and mass
scales, ``EI`` and ``rhoA``; 1 when not uncertain; ``zeta`` the inherent damping ratio)::

    K(q) = q_E K_E + L_K(q),   M(q) = q_R M_R + L_M(q),   C(q) = zeta C_1,

with ``L_K``, ``L_M`` **diagonal** on a few DOFs (root springs, tip mass and inertia:
their boxes enter ``L`` affinely), ``C_1 = 2 M0 Phi0 diag(omega0) Phi0' M0`` exactly modal
in the nominal mass-normalised modes ``Phi0`` and no viscoelastic term.

**Scaled time.** The damping sector ``|arg s| < pi/2 + delta`` is a cone, so the poles'
damping ratios do not change under ``s = a s'`` (``a > 0``).  With ``a = sqrt(q_E / q_R)``
the characteristic matrix becomes ``q_E Z'(s')`` with::

    Phi0' Z'(s') Phi0 = diag(s'^2 + 2 zeta' omega_k s' + omega_k^2)
                        + U_K diag(g_K) U_K' + s'^2 U_M diag(g_M) U_M'
                        + (Phi0' D) (eta G* H(a s')) Rows,

``zeta' = zeta / sqrt(q_E q_R)``, ``g_K,i = L_K,ii(q) / q_E - L_K,ii(q0)``, ``g_M,i =
L_M,ii(q) / q_R - L_M,ii(q0)``, ``eta = 1 / q_E``, ``U_K = Phi0[J_K, :]'`` (the support
DOFs), ``H`` the channels (``s^alpha`` or the realised filters) and ``Rows`` the mode-shape
rows of the channel DOFs.  The beam's own stiffness and mass leave the problem exactly:
what is left is one scalar per support DOF, the damping ``zeta'`` of every mode, the
controller's gain ``eta`` and time scale ``a``.  Every derived quantity is a monotone
function of the physical parameters, so its range over a physical sub-box is computed
exactly (:meth:`LowRankLoop.derived`); treating them as independent is a superset of
the true parameter set (sound) that shrinks to it as the sub-boxes shrink.

Like the modal Nyquist certificate, the ``eigh`` basis ``Phi0`` and the products
``Phi0' D``, ``G* Phi0[d, :]`` are taken as exact (residuals recorded).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import Problem
from fsf_opt.model.uncertainty import Uncertainty

from ..nyquist import ModalLoop

#: Unit roundoff.
U = np.finfo(float).eps / 2
#: Largest number of support DOFs of the low-rank parts.
MAX_SUPPORT = 8
#: Off-diagonal size (relative) up to which a matrix counts as diagonal / modal.
DIAGONAL_RTOL = 1e-10


@dataclass(frozen=True, kw_only=True)
class Derived:
    """Ranges of the derived quantities over a stack of ``n`` physical sub-boxes:
    ``(lo, hi)`` pairs of arrays; ``gK``, ``gM`` shape ``(n, nK)``, ``(n, nM)``; ``eta``,
    ``alpha``, ``zeta`` shape ``(n,)``."""

    gK: tuple
    gM: tuple
    eta: tuple
    alpha: tuple
    zeta: tuple


@dataclass(frozen=True, kw_only=True)
class LowRankLoop:
    """The data of the scaled-time characteristic matrix (module docstring).

    Mode ``k`` has ``omega_k = w[k]`` and damping ``zeta' zk[k]``: ``zk = (Phi0' C Phi0)_kk
    / (2 zeta0 omega_k)`` is 1 up to rounding (to 4e-9 on the 40-element ABE beam) and is
    kept as data, like ``Phi0``.
    ``rows`` stacks ``U_K'``, ``U_M'`` and the channel rows (``nK + nM + p`` rows of
    length ``N``); ``cols`` is ``[U_K, U_M, Phi0' D]`` (``N x (nK + nM + m)``).
    ``channels`` carries the channel functions (kind, orders, realised factors) and the
    nominal modal loop; ``gain`` is ``G*`` (``m x p``).  The parameter map: ``q0``,
    ``lo``, ``hi`` (physical box), indices ``iE``, ``iR``, ``iZ`` of ``EI``, ``rhoA``,
    ``damping_ratio`` (-1: absent; ``zeta0`` then fixed), and the diagonal coefficients
    ``ellK + kK @ (q - q0)`` of ``L_K`` (likewise ``M``).
    """

    kind: str
    w: np.ndarray
    zk: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    nK: int
    nM: int
    gain: np.ndarray
    channels: ModalLoop
    names: tuple
    q0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    iE: int
    iR: int
    iZ: int
    zeta0: float
    ellK: np.ndarray
    kK: np.ndarray
    ellM: np.ndarray
    kM: np.ndarray
    checks: dict

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.gain.shape[0]

    @property
    def p(self) -> int:
        """Number of (grouped) channels."""
        return self.gain.shape[1]

    @property
    def nc(self) -> int:
        """Size of the small determinant (``nK + nM + m``)."""
        return self.nK + self.nM + self.m

    @staticmethod
    def zeta_floor(unc: Uncertainty, zeta0: float) -> float:
        """The least scaled-time damping ``zeta'`` over the whole box of ``unc``
        (``zeta0``: the damping ratio when it is not uncertain)."""
        names = unc.names
        lo, hi = unc.box()

        def top(name):
            return hi[names.index(name)] if name in names else 1.0

        z = lo[names.index("damping_ratio")] if "damping_ratio" in names else zeta0
        return float(z / np.sqrt(top("EI") * top("rhoA")))

    def derived(self, lo: np.ndarray, hi: np.ndarray) -> Derived:
        """:class:`Derived` ranges over the physical sub-boxes ``[lo, hi]`` (``(n, P)``),
        widened outward by a few rounding units."""
        n = lo.shape[0]

        def par(i, default):
            if i < 0:
                return np.full(n, default), np.full(n, default)
            return lo[:, i], hi[:, i]

        qE, qR, z = par(self.iE, 1.0), par(self.iR, 1.0), par(self.iZ, self.zeta0)
        grow = 1 + 8 * U
        gK = _ratio_range(self.ellK, self.kK, self.q0, lo, hi, qE)
        gM = _ratio_range(self.ellM, self.kM, self.q0, lo, hi, qR)
        eta = (1 / qE[1] / grow, 1 / qE[0] * grow)
        alpha = (np.sqrt(qE[0] / qR[1]) / grow, np.sqrt(qE[1] / qR[0]) * grow)
        zeta = (z[0] / np.sqrt(qE[1] * qR[1]) / grow, z[1] / np.sqrt(qE[0] * qR[0]) * grow)
        return Derived(gK=gK, gM=gM, eta=eta, alpha=alpha, zeta=zeta)


def _ratio_range(ell, k, q0, lo, hi, qs):
    """Range of ``(ell + k (q - q0)) / q_s - ell`` per support DOF (``q_s > 0``)."""
    c = (lo + hi) / 2 - q0
    r = (hi - lo) / 2
    num_c = ell[None, :] + c @ k.T
    num_r = r @ np.abs(k.T) + 4 * U * (np.abs(ell)[None, :] + np.abs(c) @ np.abs(k.T))
    a, b = num_c - num_r, num_c + num_r
    s_lo, s_hi = qs[0][:, None], qs[1][:, None]
    cands = np.stack([a / s_lo, a / s_hi, b / s_lo, b / s_hi])
    grow = 4 * U * np.max(np.abs(cands), axis=0)
    return cands.min(axis=0) - ell - grow, cands.max(axis=0) - ell + grow


def not_applicable(problem: Problem, unc: Uncertainty, floor: float,
                   data: dict | None = None) -> str | None:
    """Why the low-rank frequency-domain box proof does not apply (``None``: it does);
    ``data``: :func:`verification.nyquist._nyquist_cert.modal_data` of ``problem`` if known."""
    s = problem.structure
    if s.is_viscoelastic:
        return "the structure is viscoelastic"
    for p in unc.parameters:
        if not p.low <= p.nominal <= p.high:
            return (f"the nominal {p.name} = {p.nominal:g} is outside its box (the proof "
                    "counts the poles at the nominal point)")
        if p.dKV is not None:
            return f"parameter {p.name!r} changes K_V"
        if p.dC is not None and p.name != "damping_ratio":
            return f"parameter {p.name!r} changes the damping matrix"
    try:
        _split(s.K, unc, "EI", "dK")
        _split(s.M, unc, "rhoA", "dM")
    except ValueError as exc:
        return str(exc)
    from ..nyquist import modal_data

    d = data or modal_data(problem)
    if d["offdiag"] > DIAGONAL_RTOL:
        return f"Phi' C Phi is not diagonal (off-diagonal {d['offdiag']:.2g} relative)"
    if not np.all(d["k"] > 0):
        return "a mode has zero frequency (rigid body)"
    zeta = d["c"] / (2 * np.sqrt(d["k"]))
    z0 = _zeta0(problem, unc)
    if z0 <= 0 or np.max(np.abs(zeta / z0 - 1)) > 1e-6:
        return "the nominal damping is not one modal damping ratio zeta0 for every mode"
    lo = LowRankLoop.zeta_floor(unc, z0) * float(np.min(zeta / z0))
    if not lo > floor * (1 + 1e-9):
        return (f"the least open-loop damping over the box ({lo:.3g}, in scaled time) is "
                f"not above the floor {floor:g}")
    return None


def _zeta0(problem: Problem, unc: Uncertainty) -> float:
    names = unc.names
    if "damping_ratio" in names:
        return float(unc.parameters[names.index("damping_ratio")].nominal)
    return float(problem.damping_ratio)


def _split(A0: np.ndarray, unc: Uncertainty, scale: str, attr: str):
    """``(ell, k, support)`` of the diagonal low-rank part of ``A(q) = q_s A_s + L(q)``."""
    names = unc.names
    N = A0.shape[0]
    L0 = A0 - (getattr(unc.parameters[names.index(scale)], attr)
               if scale in names else 0.0 * A0)
    tol = DIAGONAL_RTOL * max(float(np.max(np.abs(A0))), 1e-300)

    def offdiag(X):
        return float(np.max(np.abs(X - np.diag(np.diag(X)))))

    if scale in names and offdiag(L0) > tol:
        raise ValueError(f"{attr[1:]} minus its {scale} part is not diagonal")
    diag0 = np.diag(L0).copy() if scale in names else np.zeros(N)
    allk = np.zeros((N, len(unc.parameters)))
    for i, p in enumerate(unc.parameters):
        d = getattr(p, attr)
        if p.name == scale or d is None:
            continue
        if offdiag(d) > tol:
            raise ValueError(f"an uncertain {attr[1:]} term is not diagonal (a lumped spring "
                             "or mass)")
        allk[:, i] = np.diag(d)
    support = np.flatnonzero((np.abs(diag0) > tol) | np.any(np.abs(allk) > 0, axis=1))
    if support.size > MAX_SUPPORT:
        raise ValueError(f"the low-rank {attr[1:]} part has {support.size} DOFs "
                         f"(at most {MAX_SUPPORT})")
    return diag0[support], allk[support], support


def lowrank_loop(problem: Problem, design: Design, unc: Uncertainty, kind: str,
                 data: dict | None = None) -> LowRankLoop:
    """The :class:`LowRankLoop` of one loop (``kind`` ``"ideal"`` or ``"realised"``) of
    ``design`` over ``unc`` (call :func:`not_applicable` first; ``data`` as there)."""
    from ..nyquist import channel_rows, modal_data, modal_loop

    s = problem.structure
    data = data or modal_data(problem)
    phi = data["phi"]
    ellK, kK, JK = _split(s.K, unc, "EI", "dK")
    ellM, kM, JM = _split(s.M, unc, "rhoA", "dM")
    rows, gain, _, _ = channel_rows(problem, design, phi)
    chan = modal_loop(problem, design, kind, n_states=0, data=data)
    names = unc.names
    lo, hi = unc.box()

    def at(name):
        return names.index(name) if name in names else -1

    zeta0 = _zeta0(problem, unc)
    return LowRankLoop(
        kind=kind, w=np.sqrt(data["k"]), zk=data["c"] / (2 * zeta0 * np.sqrt(data["k"])),
        rows=np.vstack([phi[JK], phi[JM], rows]),
        cols=np.hstack([phi[JK].T, phi[JM].T, phi.T @ s.D]),
        nK=JK.size, nM=JM.size, gain=gain, channels=chan, names=names,
        q0=unc.nominal(), lo=np.asarray(lo, float), hi=np.asarray(hi, float),
        iE=at("EI"), iR=at("rhoA"), iZ=at("damping_ratio"), zeta0=zeta0,
        ellK=ellK, kK=kK, ellM=ellM, kM=kM,
        checks={"phi_residual": data["phi_residual"], "offdiag_C": data["offdiag"],
                "support_K": [s.dof_labels[i] for i in JK],
                "support_M": [s.dof_labels[i] for i in JM]})


def lowrank_value(loop: LowRankLoop, s: complex, q: np.ndarray) -> complex:
    """``f = det(I + Theta Y(s)' D(s)^-1 X)`` at one physical point ``q`` and one
    scaled-time ``s`` (``Im s > 0``; a plain floating-point value, for checks and tests)."""
    from ..nyquist import channel_values

    q = np.asarray(q, float)[None]
    der = loop.derived(q, q)
    zeta, a, eta = der.zeta[0][0], der.alpha[0][0], der.eta[0][0]
    d = s * s + zeta * 2 * loop.zk * loop.w * s + loop.w ** 2
    S = (loop.rows / d) @ loop.cols
    h, _ = channel_values(loop.channels, np.array([a * abs(s)]), float(np.angle(s)))
    nK, nM = loop.nK, loop.nM
    F = np.eye(loop.nc, dtype=complex)
    F[:nK] += der.gK[0][0][:, None] * S[:nK]
    F[nK:nK + nM] += s * s * der.gM[0][0][:, None] * S[nK:nK + nM]
    F[nK + nM:] += eta * (loop.gain * h[0][None]) @ S[nK + nM:]
    return complex(np.linalg.det(F))
