r"""Robust stability over a set of matrices: common certificate plus sampled eigen tests.

Two kinds of evidence, reported separately and honestly:

* **Common LMI certificate** (generic SDP, small ``n`` only): one unknown set
  (one ``X``) satisfying the LMI of :mod:`verification.lmi._lmi` for every vertex
  matrix :math:`A_k`.  Every form is affine in ``A``, so
  :math:`\mathcal L(\sum_k w_k A_k, X) = \sum_k w_k \mathcal L(A_k, X) \prec 0`
  for :math:`w_k \ge 0, \sum w_k = 1`: the certificate covers the whole
  **convex hull of the vertex matrices** (a matrix polytope).  Whether that
  polytope contains every matrix of a physical parameter box (``A`` is usually
  not affine in mass or stiffness) is for the caller to argue; the report says
  "convex hull of the given vertex matrices", nothing more.  The vertices share
  one balancing similarity and scale (:func:`verification.eigen._balance.balance_common`).
* **Eigen test** (Matignon 1996) at every vertex and at seeded random samples
  (given as matrices, or drawn by a callable ``sample(rng) -> A``; by default
  random convex combinations of the vertices).  This is *sampled evidence*,
  never a certificate.

Verdict: ``"unstable"`` if any tested matrix fails the eigen test (the worst one
is reported), ``"certified"`` if all pass and the common certificate verified,
``"inconclusive"`` otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from fsf_opt._errors import InputError
from fsf_opt._validate import as_square_matrix, check_options, check_order, check_positive

from ._certificate import Certificate, verdict_from
from ._certify import SDP
from .eigen import analyse, balance_common
from .lmi import default_form, solve_lmi

__all__ = ["certify_common", "COMMON"]

COMMON = "common SDP over vertices"


def _draw_samples(samples, vertices, n_samples: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    n = vertices[0].shape[0]
    if samples is None:
        w = rng.dirichlet(np.ones(len(vertices)), size=n_samples)
        return [sum(wk * V for wk, V in zip(row, vertices, strict=True)) for row in w]
    if callable(samples):
        out = []
        for i in range(n_samples):
            try:
                drawn = samples(rng)
            except Exception as exc:
                raise InputError(f"`samples` raised {type(exc).__name__}: {exc}") from exc
            out.append(as_square_matrix(drawn, f"samples(rng) #{i}"))
    else:
        out = [as_square_matrix(S, f"samples[{i}]") for i, S in enumerate(samples)]
    for i, S in enumerate(out):
        if S.shape != (n, n):
            raise InputError(f"`samples` matrix #{i} must have shape {(n, n)}; got {S.shape}")
    return out


def certify_common(
    vertices: Sequence,
    order: float,
    *,
    samples: Sequence | Callable[[np.random.Generator], Any] | None = None,
    n_samples: int = 100,
    seed: int = 0,
    form: str | None = None,
    rel_margin: float = 1e-9,
    solver_options: Mapping[str, Any] | None = None,
    loop: str = "ideal",
    sdp_max_n: int = 20,
) -> Certificate:
    """Robust certificate of ``D^order z = A z`` over a list of vertex matrices.

    Parameters
    ----------
    vertices : sequence of (n, n) array_like
        Vertex matrices (at least one).
    order : float
        Commensurate order in ``(0, 2)``.
    samples : sequence of matrices, callable, or None
        Extra matrices for the eigen test; a callable is called ``n_samples``
        times as ``samples(rng)`` with ``rng = numpy.random.default_rng(seed)``;
        ``None`` draws ``n_samples`` random convex combinations of the vertices.
    n_samples : int
        Number of samples drawn when ``samples`` is callable or None.
    seed : int
        Seed of the sample generator.
    form : str, optional
        LMI form (default: ``"smf"`` for order < 1, ``"sector"`` otherwise).
    rel_margin : float
        Relative margin of the numpy re-check.
    solver_options : mapping, optional
        Clarabel options.
    loop : str
        Label stored in the certificate.
    sdp_max_n : int
        Largest ``n`` for the common SDP; beyond it only the eigen evidence is
        gathered (verdict at best "inconclusive").

    Returns
    -------
    Certificate
        ``method`` is ``"common SDP over vertices"`` when that decided, else
        ``"eigen test"``; ``details`` has ``evidence`` (plain words),
        ``n_vertices``, ``n_samples``, per-vertex margins and the worst matrix.

    Raises
    ------
    InputError
        For bad matrices, mismatched shapes, an order outside (0, 2), or a bad form.
    """
    t0 = time.perf_counter()
    q, verts, form = _check_vertices(vertices, order, form, n_samples)
    n = verts[0].shape[0]
    rel = check_positive(rel_margin, "rel_margin", upper=1e-2)
    opts = check_options(solver_options)
    smp = _draw_samples(samples, verts, int(n_samples), int(seed))

    reports = [analyse(M, q)[0] for M in verts + smp]
    labels = [f"vertex {i}" for i in range(len(verts))] + [f"sample {j}" for j in range(len(smp))]
    worst = int(np.argmin([r.distance_margin for r in reports]))
    stable = all(r.stable for r in reports)
    n_bad = sum(not r.stable for r in reports)

    bal = balance_common(verts)
    lmi = None
    if stable and n <= sdp_max_n and bal.exact:  # eigen-unstable or inexact: none
        lmi = solve_lmi(bal.mats, q, form=form, rel_margin=rel, solver_options=opts)
    verified = lmi is not None and lmi.verified
    # an undecided matrix makes the verdict inconclusive, unless another one is
    # resolvably unstable
    undecided = [i for i, r in enumerate(reports) if not r.decided]
    decided = not undecided or any(r.decided and not r.stable for r in reports)
    if decided and not stable:
        worst = min((i for i, r in enumerate(reports) if r.decided and not r.stable),
                    key=lambda i: reports[i].distance_margin)
    verdict = verdict_from(stable, verified, decided)
    w = reports[worst]
    n_vert, n_smp = len(verts), len(smp)
    evidence, reason, method = _common_words(verdict, lmi, form, n_vert, n_smp, n_bad,
                                             labels[worst], w, n, sdp_max_n)
    if not decided:
        first = undecided[0]
        evidence = (f"eigen test at {n_vert} vertex matrices and {n_smp} samples: "
                    f"{len(undecided)} undecided, none resolvably unstable")
        reason = (f"Inconclusive: the eigen test cannot decide at {labels[first]}: "
                  f"{reports[first].reason}.")
    checks = {
        "eigen_distance_margin_min": w.distance_margin,
        "eigen_margin_rad_min": min(r.margin_rad for r in reports),
    }
    if lmi is not None:
        checks.update(lmi.checks)
    details = _details(evidence, reports, labels, worst, n_vert, lmi)
    X = None
    if verified:
        X = bal.to_original_dual(lmi.X) if form == "lyapunov" else bal.to_original(lmi.X)
    return Certificate(
        order=q,
        verdict=verdict,
        stable=stable,
        certified=verdict == "certified",
        eigen_decided=decided,
        margin_rad=checks["eigen_margin_rad_min"],
        distance_margin=w.distance_margin,
        eigenvalues=w.eigenvalues,
        unstable_eigenvalues=w.unstable_eigenvalues,
        method=method,
        solver_status=lmi.status if lmi is not None else None,
        reason=reason,
        checks=checks,
        wall_s=time.perf_counter() - t0,
        loop=loop,
        details=details,
        X=X,
    )


def _check_vertices(vertices, order, form, n_samples) -> tuple[float, list[np.ndarray], str]:
    """Validated order, vertex matrices (one shape) and LMI form of :func:`certify_common`."""
    q = check_order(order)
    if isinstance(vertices, np.ndarray) and vertices.ndim == 2:
        raise InputError("`vertices` must be a sequence of matrices; got a single matrix")
    try:
        verts = [as_square_matrix(V, f"vertices[{i}]") for i, V in enumerate(vertices)]
    except TypeError as exc:
        raise InputError("`vertices` must be a sequence of square matrices") from exc
    if not verts:
        raise InputError("`vertices` must contain at least one matrix")
    n = verts[0].shape[0]
    for i, V in enumerate(verts):
        if V.shape != (n, n):
            raise InputError(f"`vertices[{i}]` must have shape {(n, n)}; got {V.shape}")
    form = default_form(q) if form is None else form
    fits = {"smf": q < 1, "lu-chen": q < 1, "sector": q >= 1, "lyapunov": q == 1}
    if not fits.get(form, False):
        raise InputError(f"`form` {form!r} does not fit order {q!r}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
        raise InputError(f"`n_samples` must be a non-negative integer; got {n_samples!r}")
    return q, verts, form


def _common_words(verdict, lmi, form, n_vert, n_smp, n_bad, worst_label, w, n, sdp_max_n
                  ) -> tuple[str, str, str]:
    """``(evidence, reason, method)`` of a common certificate, in plain words."""
    ev_words = f"eigen test at {n_vert} vertex matrices and {n_smp} samples"
    if verdict == "certified":
        evidence = (
            f"common {form} LMI certificate for the convex hull of the {n_vert} given "
            f"vertex matrices (verified in numpy), plus the {ev_words}"
        )
        return evidence, f"Certified over the convex hull of the vertex matrices: {lmi.reason}.", \
            COMMON
    if verdict == "unstable":
        reason = (f"Unstable at {worst_label} ({n_bad} of {n_vert + n_smp} tested): "
                  f"{w.reason}.")
        return f"{ev_words}: {n_bad} unstable", reason, "eigen test"
    why = (f"no common SDP attempted (n = {n} > sdp_max_n = {sdp_max_n})" if lmi is None
           else lmi.reason)
    return (f"{ev_words}: all stable (sampled evidence, not a certificate)",
            f"Inconclusive: every tested matrix is eigen-stable, but {why}.", "eigen test")


def _details(evidence, reports, labels, worst, n_vert, lmi) -> dict:
    return {
        "evidence": evidence,
        "n_vertices": n_vert,
        "n_samples": len(reports) - n_vert,
        "worst": labels[worst],
        "vertex_margin_rad": [r.margin_rad for r in reports[:n_vert]],
        "vertex_distance_margin": [r.distance_margin for r in reports[:n_vert]],
        "sample_distance_margin_min": (
            min(r.distance_margin for r in reports[n_vert:]) if len(reports) > n_vert else None
        ),
        "unstable": [labels[i] for i, r in enumerate(reports) if not r.stable],
        "lmi_method": SDP if lmi is not None else None,
    }
