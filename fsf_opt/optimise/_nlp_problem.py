"""The scaled NLP of :func:`fsf_opt.optimise.nlp.design_output_feedback`.

The decision variables are the free entries of ``F`` divided by a dimensionally
consistent scale; :class:`NlpProblem` evaluates ``f(z)`` (the index, plus the decay
barrier and the penalty hook) and its exact gradient, and the constraint hook, with a
small cache so that IPOPT's repeated calls at one point cost one Lyapunov solve.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import SolverError
from fsf_opt.realised.performance import deferred_gradient, evaluate_loop


class NlpProblem:
    """Scaled objective ``f(z)`` and gradient on the free entries, with a cache."""

    def __init__(self, A, B, C, Q, R, X0, rows, cols, *, decay, rtol, F_ref, penalty=None,
                 constraint=None):
        self.A, self.B, self.C, self.Q, self.R, self.X0 = A, B, C, Q, R, X0
        self.rows, self.cols = rows, cols
        self.decay, self.rtol = decay, rtol
        self.penalty, self.constraint = penalty, constraint
        self.mu = 0.0
        self.shape = (B.shape[1], C.shape[0])
        ev = self._eval(F_ref, barrier=decay > 0)
        if not ev.stable:  # pragma: no cover - callers pass a stabilising F_ref
            raise SolverError("internal error: reference gain is not stabilising")
        self.J0 = ev.J if ev.J > 0 else 1.0
        self.b0 = ev.barrier if ev.barrier else 1.0
        # Dimensionally consistent scale of F_ij: u_i rms over y_j rms at F_ref.
        m = self.shape[0]
        L = ev.L
        y2 = np.einsum("ij,jk,ik->i", C, L, C)
        u2 = self.J0 / (2.0 * m * np.diag(R))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.sqrt(u2[rows] / y2[cols])
        s[~np.isfinite(s) | (s <= 0)] = 1.0
        self.scale = s
        self._cache: dict[bytes, tuple[float, np.ndarray | None, float]] = {}
        self._con_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._pending: dict = {}  # evaluations awaiting their gradient

    def _eval(self, F, *, barrier, gradient=True):
        return evaluate_loop(self.A, self.B, self.C, F, self.Q, self.R, self.X0, gradient=gradient,
                         rtol=self.rtol, decay=self.decay, barrier=barrier)

    def _gradient(self, ev, F) -> np.ndarray:
        """``dJ/dF`` of an evaluation made without the gradient (same Schur form)."""
        return deferred_gradient(ev, self.B, self.C, F, self.R, self.X0)

    def gain(self, z) -> np.ndarray:
        F = np.zeros(self.shape)
        F[self.rows, self.cols] = self.scale * np.asarray(z, dtype=np.float64).ravel()
        return F

    def z_of(self, F) -> np.ndarray:
        return F[self.rows, self.cols] / self.scale

    def value(self, z) -> tuple[float, float]:
        """``(f, J)`` at ``z`` (``inf`` outside the domain), without the gradient.

        IPOPT's line search evaluates ``f`` at several trial points per iteration and the
        gradient only at the accepted one, so the adjoint Lyapunov solve is deferred to
        :meth:`evaluate` (on the Schur form kept from here: identical numbers).
        """
        key = self._key(z)
        hit = self._cache.get(key)
        if hit is None:
            hit = self._compute(np.asarray(z, dtype=np.float64).ravel(), key,
                                gradient=self.mu > 0)
        return hit[0], hit[2]

    def evaluate(self, z) -> tuple[float, np.ndarray | None, float]:
        """``(f, df/dz, J)``; ``f = J = inf`` and no gradient outside the domain."""
        z = np.asarray(z, dtype=np.float64).ravel()
        key = self._key(z)
        hit = self._cache.get(key)
        if hit is not None and (hit[1] is not None or not np.isfinite(hit[0])):
            return hit
        pending = self._pending.pop(key, None)
        if hit is None or pending is None:
            return self._compute(z, key, gradient=True)
        F = self.gain(z)
        g = self._gradient(pending, F) / self.J0
        if self.penalty is not None:
            g = g + np.asarray(self.penalty(F)[1]) / self.J0
        out = (hit[0], g[self.rows, self.cols] * self.scale, hit[2])
        self._cache[key] = out
        return out

    def _key(self, z) -> bytes:
        return np.asarray(z, dtype=np.float64).ravel().tobytes() + np.float64(self.mu).tobytes()

    def _compute(self, z, key, *, gradient):
        F = self.gain(z)
        ev = self._eval(F, barrier=self.mu > 0, gradient=gradient)
        if not ev.stable or not np.isfinite(ev.J) or (self.mu > 0 and not ev.barrier > 0):
            out = (np.inf, None, np.inf)
        else:
            f = ev.J / self.J0
            g = None if ev.gradient is None else ev.gradient / self.J0
            if self.mu > 0:
                f += self.mu * np.log(ev.barrier / self.b0)
                g = g + self.mu * ev.barrier_gradient / ev.barrier
            if self.penalty is not None:
                pv, pg = self.penalty(F)
                f += float(pv) / self.J0
                if g is not None:
                    g = g + np.asarray(pg) / self.J0
            out = (float(f), None if g is None else g[self.rows, self.cols] * self.scale, ev.J)
            if g is None:  # keep the Schur form for the gradient (a few points only)
                if len(self._pending) >= 4:
                    self._pending.pop(next(iter(self._pending)))
                self._pending[key] = ev
        if len(self._cache) > 64:
            self._cache.clear()
            self._pending.clear()
        self._cache[key] = out
        return out

    def constraints(self, z) -> tuple[np.ndarray, np.ndarray]:
        """``(g, dg/dz)`` of the constraint hook at ``z`` (cached)."""
        z = np.asarray(z, dtype=np.float64).ravel()
        key = z.tobytes()
        hit = self._con_cache.get(key)
        if hit is None:
            gv, gj = self.constraint(self.gain(z))
            gv = np.asarray(gv, dtype=np.float64).ravel()
            gj = np.asarray(gj, dtype=np.float64)[:, self.rows, self.cols] * self.scale
            if len(self._con_cache) > 64:
                self._con_cache.clear()
            hit = self._con_cache[key] = (gv, gj)
        return hit

    def feasible(self, z) -> bool:
        """Constraint hook satisfied at ``z`` (always True without one)."""
        if self.constraint is None:
            return True
        tol = float(getattr(self.constraint, "tol", 1e-6))
        return bool(np.all(self.constraints(z)[0] >= np.asarray(self.constraint.lower) - tol))
