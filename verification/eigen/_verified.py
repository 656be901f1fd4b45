r"""The verified deciding layer: the sector test on rigorous enclosures (Arb).

When the floating-point eigen test (:mod:`verification.eigen._eigen`) cannot decide,
:func:`verify` decides :math:`|\arg\lambda| > q\pi/2` for every eigenvalue of
``A`` with rigorous enclosures computed by python-flint (Arb):

* ``A`` is taken exactly (every binary64 entry is exact in Arb) and balanced by
  powers of two in exponent space (:func:`verification.eigen._balance.exponent_balance`,
  exact in Arb, whose exponent range is unbounded);
* the strongly connected components of its non-zero pattern give an exact block
  triangular form (in topological order the matrix is block upper triangular, so
  its spectrum is the union of those of the diagonal blocks); a ``1 x 1`` block
  is its own exact eigenvalue;
* each larger block is enclosed by :mod:`verification.eigen._enclose` (Gershgorin
  discs of a refined modal form, then ``acb_mat.eig``, then for ``n <=
  charpoly_max_n`` the exact characteristic polynomial with certified roots),
  raising the precision through ``precisions`` until every disc is decided;
* an eigenvalue is 0 only when proved so: a block is exactly singular
  (:func:`exactly_singular`: rank over the rationals), and a zero eigenvalue is
  on the boundary of the sector (not asymptotically stable).

Verdict: **stable** when every disc lies strictly outside the closed unstable
sector; **unstable** when a group of discs, disjoint from the others, lies
strictly inside it (it holds at least one eigenvalue), or a block is exactly
singular; otherwise **undecided** (budget spent: block size above ``max_n``,
or CPU time above ``seconds``, or the top precision reached).  The margin
:math:`\min|\arg\lambda| - q\pi/2` is returned as a rigorous enclosure
``[lo, hi]`` (rounded outwards to binary64).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ._balance import exponent_balance

__all__ = ["Verified", "verify", "exactly_singular", "PRECISIONS"]

#: precisions (bits) tried in turn
PRECISIONS = (64, 128, 256, 512)
_P61 = 2**61 - 1  # a prime for the quick non-singularity proof


@dataclass(frozen=True, kw_only=True)
class Verified:
    """Outcome of the verified layer (module docstring)."""

    decided: bool
    stable: bool
    margin: tuple[float, float] = (float("nan"), float("nan"))
    bits: int = 0
    method: str = ""
    reason: str = ""
    eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    unstable: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    wall_s: float = 0.0
    cpu_s: float = 0.0
    blocks: int = 0


def _ratio_rows(M: np.ndarray) -> list[list[int]]:
    """Integer rows proportional (by powers of two) to the rows of ``M`` (exact)."""
    out = []
    for row in M:
        pairs = [float(x).as_integer_ratio() for x in row]
        den = max(d for _, d in pairs)
        out.append([num * (den // d) for num, d in pairs])
    return out


def exactly_singular(M: np.ndarray, *, max_n: int = 200) -> bool | None:
    """Whether the binary64 matrix ``M`` is exactly singular (rank over the rationals).

    ``False`` is proved by a full rank modulo the prime ``2^61 - 1`` (a non-zero
    determinant modulo ``p`` is non-zero); ``True`` by the exact integer rank of
    ``M`` with its rows scaled by powers of two.  ``None`` when python-flint is
    missing or ``M`` is larger than ``max_n``.
    """
    n = M.shape[0]
    if n == 0:
        return False
    if not np.all(np.any(M != 0, axis=1)) or not np.all(np.any(M != 0, axis=0)):
        return True
    if n > max_n:
        return None
    try:
        import flint
    except ImportError:  # pragma: no cover - python-flint is a test dependency
        return None
    rows = _ratio_rows(M)
    flat = [v % _P61 for row in rows for v in row]
    if flint.nmod_mat(n, n, flat, _P61).rank() == n:
        return False
    return flint.fmpz_mat(rows).rank() < n


def _fmpq_block(flint, B: np.ndarray, d: np.ndarray):
    """Exact ``fmpq_mat`` of ``diag(2^-d) B diag(2^d)``."""
    n = B.shape[0]
    vals = []
    for i in range(n):
        for j in range(n):
            num, den = float(B[i, j]).as_integer_ratio()
            k = int(d[j] - d[i])
            num, den = (num * 2**k, den) if k >= 0 else (num, den * 2**-k)
            vals.append(flint.fmpq(num, den))
    return flint.fmpq_mat(n, n, vals)


def _arb_block(flint, B: np.ndarray, d: np.ndarray):
    """Exact ``arb_mat`` of ``diag(2^-d) B diag(2^d)`` (entries ``m 2^(e + d_j - d_i)``)."""
    n = B.shape[0]
    rows = []
    for i in range(n):
        row = []
        for j in range(n):
            m, e = flint.arb(float(B[i, j])).man_exp()
            row.append(flint.arb((m, e + int(d[j] - d[i]))))
        rows.append(row)
    return flint.arb_mat(rows)


def _approx(B: np.ndarray, d: np.ndarray) -> np.ndarray | None:
    """Binary64 eigenvectors of the balanced block (None if not computable)."""
    K = d[None, :] - d[:, None]
    with np.errstate(all="ignore"):
        Bd = np.ldexp(B, np.clip(K, -4000, 4000).astype(np.int32))
        top = float(np.max(np.abs(Bd)))
        if not np.isfinite(top) or top == 0:
            return None
        Bd = Bd * 2.0 ** -math.frexp(top)[1]
    try:
        _, V = np.linalg.eig(Bd)
    except np.linalg.LinAlgError:
        return None
    return V if np.all(np.isfinite(V)) else None


def _block(flint, B, theta, opts, clock) -> dict:
    """Decide one irreducible block (``B`` binary64, exact): a :func:`judge` dict."""
    from ._enclose import Discs, arb_eig, charpoly_roots, gershgorin, judge

    n = B.shape[0]
    arb = flint.arb
    if n == 1:
        x = float(B[0, 0])
        c = flint.acb(x)
        res = judge(Discs([c], [arb(0)], 0, "exact"), theta) if x != 0 else None
        if res is None:
            return {"status": "unstable", "lo": arb(0), "hi": arb(0), "unstable": [0],
                    "centres": [0j], "how": "exact zero", "bits": 0}
        return {**res, "centres": [complex(x)], "how": "exact", "bits": 0}
    if n > opts["max_n"]:
        return {"status": "open", "why": f"a block of size {n} > max_n={opts['max_n']}"}
    d = exponent_balance(B)
    Ba = _arb_block(flint, B, d)
    tried = []
    discs, res = None, {"status": "open"}
    V = _approx(B, d)
    if V is not None:
        discs, res = gershgorin(Ba, V, opts["precisions"], clock, theta=theta)
        tried.append("Gershgorin")
    if res.get("status") == "open" and n <= opts["eig_max_n"] and clock():
        got = arb_eig(Ba, opts["precisions"], clock)
        tried.append("acb_mat.eig")
        if got is not None:
            discs, res = got, judge(got, theta)
    if res.get("status") == "open" and n <= opts["charpoly_max_n"] and clock():
        Q = _fmpq_block(flint, B, d)
        tried.append("charpoly")
        if Q.det() == 0:
            return {"status": "unstable", "lo": arb(0), "hi": arb(0), "unstable": [],
                    "centres": [], "how": "exact singularity (det = 0)", "bits": 0}
        got = charpoly_roots(Q, opts["precisions"], clock)
        if got is not None:
            discs, res = got, judge(got, theta)
    if res.get("maybe_zero") and res.get("status") == "open" and exactly_singular(B):
        return {"status": "unstable", "lo": arb(0), "hi": arb(0), "unstable": [],
                "centres": [], "how": "exact singularity (rank)", "bits": 0}
    if discs is None or res.get("status") == "open":
        why = "undecided after " + (", ".join(tried) or "no method")
        if not clock():
            why += f" (CPU budget {opts['seconds']:g} s spent)"
        return {"status": "open", "why": why, **({} if discs is None else {
            "centres": [complex(z.mid()) for z in discs.centres]})}
    return {**res, "centres": [complex(z.mid()) for z in discs.centres], "how": discs.how,
            "bits": discs.bits}


def _down(x) -> float:
    """Binary64 lower bound of the Arb ball ``x``."""
    lo = x.lower()
    v = float(lo)
    return float(np.nextafter(v, -np.inf)) if v > lo else v


def _up(x) -> float:
    hi = x.upper()
    v = float(hi)
    return float(np.nextafter(v, np.inf)) if v < hi else v


def _parts(A: np.ndarray) -> list[np.ndarray]:
    n = A.shape[0]
    ncomp, lab = connected_components(csr_matrix(A != 0), directed=True, connection="strong")
    return [np.arange(n)] if ncomp == 1 else [np.flatnonzero(lab == k) for k in range(ncomp)]


def verify(
    A: np.ndarray,
    q: float,
    *,
    max_n: int = 200,
    seconds: float = 5.0,
    precisions: tuple[int, ...] = PRECISIONS,
    eig_max_n: int = 60,
    charpoly_max_n: int = 30,
) -> Verified:
    """Decide the sector test of ``D^q z = A z`` on rigorous enclosures (module docstring).

    Parameters
    ----------
    A : (n, n) ndarray
        Finite real matrix (validated by the caller).
    q : float
        Commensurate order in ``(0, 2)``.
    max_n : int
        Largest irreducible block enclosed (larger: undecided).
    seconds : float
        CPU-time budget (checked between precision steps).
    precisions : tuple of int
        Arb precisions in bits, tried in turn.
    eig_max_n, charpoly_max_n : int
        Largest blocks for the ``acb_mat.eig`` and characteristic-polynomial
        fallbacks.

    Returns
    -------
    Verified
        Never raises on numerical trouble (undecided with the reason).
    """
    t0, c0 = time.perf_counter(), time.thread_time()

    def done(**kw) -> Verified:
        return Verified(wall_s=time.perf_counter() - t0, cpu_s=time.thread_time() - c0, **kw)

    try:
        import flint
    except ImportError:  # pragma: no cover - python-flint is a test dependency
        return done(decided=False, stable=False, reason="python-flint is not installed")
    opts = {"max_n": max_n, "seconds": seconds, "precisions": tuple(precisions),
            "eig_max_n": eig_max_n, "charpoly_max_n": charpoly_max_n}

    def clock(need: float = 0.0) -> bool:
        """Whether ``need`` more CPU seconds still fit in the budget."""
        return time.thread_time() - c0 + need < seconds

    with flint.ctx.workprec(max(precisions)):
        theta = flint.arb(q) * flint.arb.pi() / 2
    parts = _parts(A)
    results = []
    for idx in sorted(parts, key=len):
        try:
            res = _block(flint, A[np.ix_(idx, idx)], theta, opts, clock)
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
            res = {"status": "open", "why": f"enclosure failed ({type(exc).__name__}: {exc})"}
        results.append(res)
        if res["status"] == "unstable":
            break
    return _combine(flint, results, theta, len(parts), done)


def _combine(flint, results: list[dict], theta, n_blocks: int, done) -> Verified:
    arb = flint.arb
    pi = arb.pi()
    status = [r["status"] for r in results]
    lo, hi = pi, pi
    for r in results:
        if r["status"] != "open":
            lo, hi = lo.min(r["lo"]), hi.min(r["hi"])
    if len(results) < n_blocks or "open" in status:
        lo = arb(0)
    centres = np.array([z for r in results for z in r.get("centres", [])], dtype=complex)
    unstable = np.array([r["centres"][i] for r in results if r["status"] == "unstable"
                         for i in r.get("unstable", []) if i < len(r["centres"])], dtype=complex)
    bits = max((r.get("bits", 0) for r in results if r["status"] != "open"), default=0)
    hows = sorted({r["how"] for r in results if r["status"] != "open"})
    margin = (_down(lo - theta), _up(hi - theta))
    if "unstable" in status:
        r = results[status.index("unstable")]
        exact = r["how"].startswith("exact")
        method = r["how"] if exact else f"verified enclosure, {r['bits']} bits"
        return done(decided=True, stable=False, margin=margin, bits=r.get("bits", 0),
                    method=method, eigenvalues=centres, unstable=unstable, blocks=n_blocks,
                    reason=(f"{method}" + ("" if exact else f" ({r['how']})") + ": an "
                            "eigenvalue lies in the unstable sector or at 0"))
    if all(s == "stable" for s in status) and len(results) == n_blocks:
        method = f"verified enclosure, {bits} bits" if bits else "exact (triangular blocks)"
        return done(decided=True, stable=True, margin=margin, bits=bits, method=method,
                    eigenvalues=centres, blocks=n_blocks,
                    reason=(f"{method} ({', '.join(hows)} over {n_blocks} irreducible "
                            "block(s)): every eigenvalue lies in a disc strictly outside "
                            "the unstable sector"))
    why = "; ".join(r["why"] for r in results if r["status"] == "open")
    return done(decided=False, stable=False, margin=margin, eigenvalues=centres,
                blocks=n_blocks, reason=why)
