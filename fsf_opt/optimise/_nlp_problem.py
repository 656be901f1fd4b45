"""The scaled NLP of :func:`fsf_opt.optimise.nlp.design_output_feedback`.

The decision variables are the free entries of ``F`` divided by a dimensionally
consistent scale; :class:`NlpProblem` evaluates ``f(z)`` (the index, plus the decay
barrier and the penalty hook) and its exact gradient, and the constraint hook, with a
small cache so that IPOPT's repeated calls at one point cost one Lyapunov solve.
"""

from __future__ import annotations

import numpy as np

from fsf_opt._errors import SolverError
from fsf_opt.realised.performance import _evaluate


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

    def _eval(self, F, *, barrier):
        return _evaluate(self.A, self.B, self.C, F, self.Q, self.R, self.X0, gradient=True,
                         rtol=self.rtol, decay=self.decay, barrier=barrier)

    def gain(self, z) -> np.ndarray:
        F = np.zeros(self.shape)
        F[self.rows, self.cols] = self.scale * np.asarray(z, dtype=np.float64).ravel()
        return F

    def z_of(self, F) -> np.ndarray:
        return F[self.rows, self.cols] / self.scale

    def evaluate(self, z) -> tuple[float, np.ndarray | None, float]:
        """``(f, df/dz, J)``; ``f = J = inf`` and no gradient outside the domain."""
        z = np.asarray(z, dtype=np.float64).ravel()
        key = z.tobytes() + np.float64(self.mu).tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        ev = self._eval(self.gain(z), barrier=self.mu > 0)
        if not ev.stable or not np.isfinite(ev.J) or (self.mu > 0 and not ev.barrier > 0):
            out = (np.inf, None, np.inf)
        else:
            f = ev.J / self.J0
            g = ev.gradient / self.J0
            if self.mu > 0:
                f += self.mu * np.log(ev.barrier / self.b0)
                g = g + self.mu * ev.barrier_gradient / ev.barrier
            if self.penalty is not None:
                pv, pg = self.penalty(self.gain(z))
                f += float(pv) / self.J0
                g = g + np.asarray(pg) / self.J0
            out = (float(f), g[self.rows, self.cols] * self.scale, ev.J)
        if len(self._cache) > 64:
            self._cache.clear()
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
