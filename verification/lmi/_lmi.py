r"""LMI certificates for :math:`D^q z = A z`, posed in cvxpy and solved by Clarabel.

All forms are homogeneous in the unknowns, so strictness is imposed by
normalisation: every positivity block is constrained :math:`\succeq I` and every
stability block :math:`\preceq -I` (a strictly feasible solution can always be
scaled to meet both).  ``A`` is first balanced and scaled by powers of two
(:mod:`verification.eigen._balance`), which is exact.  Solving and the numpy
re-check are in :mod:`verification.lmi._sdp`.

Forms (``theta`` and ``phi`` below; all verified against the eigenvalue test on
random systems with eigenvalues placed at known angles, see
``tests/test_verification_lmi.py``):

``"smf"``, :math:`0 < q < 1` (Sabatier, Moze & Farges 2010):
    complex Hermitian :math:`X = X_r + i X_i \succ 0` with
    :math:`A Q + Q^{\mathsf T} A^{\mathsf T} \prec 0`,
    :math:`Q = \operatorname{Re}(r X) = \cos\phi\, X_r - \sin\phi\, X_i`,
    :math:`r = e^{i\phi}`, :math:`\phi = (1-q)\pi/2`.  Real form: :math:`X_r`
    symmetric, :math:`X_i` skew, :math:`[[X_r, -X_i], [X_i, X_r]] \succ 0`.
    (The sign of :math:`\phi` is immaterial: :math:`X \succ 0` iff
    :math:`\bar X \succ 0`; the paper writes :math:`rX + \bar r\bar X = 2Q`.)
``"lu-chen"``, :math:`0 < q < 1` (Lu & Chen 2010, IEEE TAC 55(1)):
    symmetric :math:`P_{11}, P_{21}`, skew :math:`P_{12}, P_{22}` with
    :math:`[[P_{k1}, P_{k2}], [-P_{k2}, P_{k1}]] \succ 0` (k = 1, 2) and
    :math:`\sum_{i,j} \operatorname{Sym}\{\Theta_{ij} \otimes (A P_{ij})\} \prec 0`,
    :math:`\Theta_{11} = [[s, -c], [c, s]]`, :math:`\Theta_{12} = [[c, s], [-s, c]]`,
    :math:`\Theta_{21} = [[s, c], [-c, s]]`, :math:`\Theta_{22} = [[-c, s], [-s, -c]]`,
    :math:`s = \sin\theta`, :math:`c = \cos\theta`, :math:`\theta = q\pi/2`
    (:math:`\operatorname{Sym}\{M\} = M + M^{\mathsf T}`); the choice
    :math:`\theta = \pi - q\pi/2` gave the same verdicts in our experiments.  It
    has twice the unknowns of ``"smf"`` and serves as an independent cross-check.
``"sector"``, :math:`1 \le q < 2` (Moze, Sabatier & Oustaloup 2005/2007; the
    conic-sector LMI region of Chilali & Gahinet 1996):
    symmetric :math:`X \succ 0` with
    :math:`\beta \otimes (A X) + \beta^{\mathsf T} \otimes (X A^{\mathsf T}) \prec 0`,
    :math:`\beta = [[\sin\theta, \cos\theta], [-\cos\theta, \sin\theta]]`,
    :math:`\theta = \pi - q\pi/2`, i.e.
    :math:`[[\sin\theta(AX + XA^{\mathsf T}), \cos\theta(AX - XA^{\mathsf T})],
    [\cos\theta(XA^{\mathsf T} - AX), \sin\theta(AX + XA^{\mathsf T})]] \prec 0`.
    For a scalar :math:`\lambda = x + iy` the block has eigenvalues
    :math:`2(x\sin\theta \pm |y|\cos\theta)`, negative iff
    :math:`|\arg(-\lambda)| < \theta`, i.e. :math:`|\arg\lambda| > q\pi/2`.
    At :math:`q = 1` it is the Lyapunov LMI twice.
``"lyapunov"``, :math:`q = 1` (ordinary LTI, realised loop):
    symmetric :math:`P \succ 0` with :math:`A^{\mathsf T} P + P A \prec 0`.
    Regional variants reuse the forms above: decay rate :math:`\alpha` is
    ``"lyapunov"`` for :math:`A + \alpha I`; a minimum damping ratio
    :math:`\zeta` is the conic sector of half-angle :math:`\arccos\zeta`
    (Chilali & Gahinet 1996), i.e. ``"sector"`` with
    :math:`q = 2 - 2\arccos(\zeta)/\pi`.

References
----------
J. Sabatier, M. Moze, C. Farges, "LMI stability conditions for fractional order
systems", Comput. Math. Appl. 59 (2010) 1594-1609.
J.-G. Lu, Y.-Q. Chen, "Robust stability and stabilization of fractional-order
interval systems with the fractional order alpha: the 0 < alpha < 1 case",
IEEE Trans. Automat. Control 55(1) (2010) 152-158.
M. Moze, J. Sabatier, A. Oustaloup, "LMI characterization of fractional systems
stability", in Advances in Fractional Calculus, Springer, 2007, pp. 419-434.
M. Chilali, P. Gahinet, "H-infinity design with pole placement constraints: an
LMI approach", IEEE Trans. Automat. Control 41(3) (1996) 358-367.
N. J. Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., SIAM 2002.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import InputError

__all__ = ["FORMS", "default_form", "lmi_blocks", "pose", "certificate_matrix"]

FORMS = ("smf", "lu-chen", "sector", "lyapunov")


def default_form(q: float) -> str:
    """``"smf"`` for ``0 < q < 1``, ``"sector"`` for ``1 <= q < 2``."""
    return "smf" if q < 1 else "sector"


def _skew_basis(n: int):
    import scipy.sparse as sp

    iu, ju = np.triu_indices(n, 1)
    m = iu.size
    rows = np.concatenate([iu * n + ju, ju * n + iu])
    cols = np.concatenate([np.arange(m), np.arange(m)])
    vals = np.concatenate([np.ones(m), -np.ones(m)])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n * n, m))


def _skew_var(cp, n: int):
    """A skew-symmetric cvxpy expression and a function rebuilding its value."""
    if n < 2:
        zero = np.zeros((n, n))
        return cp.Constant(zero), lambda: zero
    basis = _skew_basis(n)
    v = cp.Variable(basis.shape[1])
    expr = cp.reshape(basis @ v, (n, n), order="C")

    def value() -> np.ndarray:
        return (basis @ v.value).reshape(n, n)

    return expr, value


def _sym(cp, M):
    return 0.5 * (M + M.T)


def _smf_q(q: float, Xr, Xi):
    phi = (1.0 - q) * np.pi / 2
    return np.cos(phi) * Xr - np.sin(phi) * Xi


def _lu_chen_thetas(q: float) -> list[np.ndarray]:
    th = q * np.pi / 2
    s, c = np.sin(th), np.cos(th)
    return [
        np.array([[s, -c], [c, s]]),
        np.array([[c, s], [-s, c]]),
        np.array([[s, c], [-c, s]]),
        np.array([[-c, s], [-s, -c]]),
    ]


def _sector_beta(q: float) -> np.ndarray:
    th = np.pi - q * np.pi / 2
    return np.array([[np.sin(th), np.cos(th)], [-np.cos(th), np.sin(th)]])


def _realify(Xr: np.ndarray, Xi: np.ndarray) -> np.ndarray:
    return np.block([[Xr, -Xi], [Xi, Xr]])


def lmi_blocks(form: str, q: float, A: np.ndarray, unknowns: dict) -> tuple[list, list, list]:
    """Numeric LMI pieces for given unknowns: (positivity blocks, stability block, N blocks).

    Works on numpy arrays; used by the re-check and by :mod:`verification.modal._modal`.
    """
    if form == "smf":
        Xr, Xi = unknowns["Xr"], unknowns["Xi"]
        Q = _smf_q(q, Xr, Xi)
        AQ = A @ Q
        return [_realify(Xr, Xi)], AQ + AQ.T, [Q]
    if form == "lu-chen":
        P = unknowns
        ps = [P["P11"], P["P12"], P["P21"], P["P22"]]
        M = sum(np.kron(Th, A @ Pm) for Th, Pm in zip(_lu_chen_thetas(q), ps, strict=True))
        pos = [
            np.block([[P["P11"], P["P12"]], [-P["P12"], P["P11"]]]),
            np.block([[P["P21"], P["P22"]], [-P["P22"], P["P21"]]]),
        ]
        return pos, M + M.T, ps
    if form == "sector":
        X = unknowns["X"]
        K = np.kron(_sector_beta(q), A @ X)
        return [X], K + K.T, [X]
    if form == "lyapunov":
        P = unknowns["P"]
        PA = P @ A
        return [P], PA + PA.T, [P]
    raise InputError(f"`form` must be one of {FORMS}; got {form!r}")


def pose(cp, form: str, q: float, mats, objective: str):
    """Build the cvxpy problem; return it and a function giving the unknowns' values."""
    n = mats[0].shape[0]
    cons = []
    if form == "smf":
        Xr = cp.Variable((n, n), symmetric=True)
        Xi, xi_val = _skew_var(cp, n)
        XX = cp.bmat([[Xr, -Xi], [Xi, Xr]])
        cons.append(_sym(cp, XX) >> np.eye(2 * n))
        Q = _smf_q(q, Xr, Xi)
        for A in mats:
            AQ = A @ Q
            cons.append(_sym(cp, AQ + AQ.T) << -np.eye(n))
        obj = cp.trace(Xr)

        def values():
            xr = Xr.value
            return {"Xr": 0.5 * (xr + xr.T), "Xi": xi_val()}

    elif form == "lu-chen":
        P11 = cp.Variable((n, n), symmetric=True)
        P21 = cp.Variable((n, n), symmetric=True)
        P12, v12 = _skew_var(cp, n)
        P22, v22 = _skew_var(cp, n)
        I2 = np.eye(2 * n)
        cons.append(_sym(cp, cp.bmat([[P11, P12], [-P12, P11]])) >> I2)
        cons.append(_sym(cp, cp.bmat([[P21, P22], [-P22, P21]])) >> I2)
        for A in mats:
            M = 0
            for Th, Pm in zip(_lu_chen_thetas(q), (P11, P12, P21, P22), strict=True):
                M = M + cp.kron(Th, A @ Pm)
            cons.append(_sym(cp, M + M.T) << -I2)
        obj = cp.trace(P11) + cp.trace(P21)

        def values():
            p11, p21 = P11.value, P21.value
            return {
                "P11": 0.5 * (p11 + p11.T),
                "P12": v12(),
                "P21": 0.5 * (p21 + p21.T),
                "P22": v22(),
            }

    elif form == "sector":
        X = cp.Variable((n, n), symmetric=True)
        cons.append(X >> np.eye(n))
        beta = _sector_beta(q)
        for A in mats:
            K = cp.kron(beta, A @ X)
            cons.append(_sym(cp, K + K.T) << -np.eye(2 * n))
        obj = cp.trace(X)

        def values():
            x = X.value
            return {"X": 0.5 * (x + x.T)}

    elif form == "lyapunov":
        P = cp.Variable((n, n), symmetric=True)
        cons.append(P >> np.eye(n))
        for A in mats:
            PA = P @ A
            cons.append(_sym(cp, PA + PA.T) << -np.eye(n))
        obj = cp.trace(P)

        def values():
            p = P.value
            return {"P": 0.5 * (p + p.T)}

    else:
        raise InputError(f"`form` must be one of {FORMS}; got {form!r}")
    goal = cp.Minimize(0) if objective == "feasibility" else cp.Minimize(obj / n)
    return cp.Problem(goal, cons), values


def certificate_matrix(form: str, unknowns: dict) -> np.ndarray:
    """The certificate as one real matrix (realified for complex forms)."""
    if form == "smf":
        return _realify(unknowns["Xr"], unknowns["Xi"])
    if form == "lu-chen":
        P = unknowns
        n = P["P11"].shape[0]
        Z = np.zeros((2 * n, 2 * n))
        B1 = np.block([[P["P11"], P["P12"]], [-P["P12"], P["P11"]]])
        B2 = np.block([[P["P21"], P["P22"]], [-P["P22"], P["P21"]]])
        return np.block([[B1, Z], [Z, B2]])
    return unknowns["P"] if form == "lyapunov" else unknowns["X"]
