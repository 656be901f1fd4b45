"""Adversarial family for ``certify`` judged against exact eigenvalues (issue 10).

Matrices from :mod:`adversarial_matrices` (huge/tiny power-of-two scalings,
near-zero eigenvalues, ill-conditioned eigenvectors, near-Jordan chains,
block-triangular badly balanced matrices, eigenvalues of very different
magnitudes, boundary-close sectors; sizes 2-60, orders 0.3-1.8) have exactly
known eigenvalues, so the reference verdict and margin are exact.  Asserted:
no "certified" for an unstable matrix, no "unstable" for a stable one whose
reference margin exceeds 1e-4 rad, at most 10 % inconclusive among those, and
the reported margin error bound covers the true error of ``margin_rad``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from adversarial_matrices import CATEGORIES, family  # noqa: E402

from verification import certify  # noqa: E402

CLEAR = 1e-4


def _judge(cases, sdp_max_n=12):
    rows = [(c, certify(c.A, c.q, sdp_max_n=sdp_max_n)) for c in cases]
    clear = [(c, r) for c, r in rows if c.stable and c.margin > CLEAR]
    return {
        "rows": rows,
        "false_certified": [(c, r) for c, r in rows if r.certified and not c.stable],
        "false_unstable": [(c, r) for c, r in clear if r.verdict == "unstable"],
        "inconclusive": [(c, r) for c, r in clear if r.verdict == "inconclusive"],
        "n_clear": len(clear),
        "margin_miss": [
            (c, r)
            for c, r in rows
            if r.stable and abs(r.margin_rad - c.margin) > r.margin_error_rad + 1e-15
        ],
    }


def _check(res):
    def show(lst):
        return [(c.category, c.A.shape[0], round(c.q, 3), c.margin, r.reason[:200]) for c, r in lst]

    assert not res["false_certified"], show(res["false_certified"])
    assert not res["false_unstable"], show(res["false_unstable"])
    assert not res["margin_miss"], show(res["margin_miss"])
    assert len(res["inconclusive"]) <= 0.10 * res["n_clear"], show(res["inconclusive"])


@pytest.fixture(scope="module")
def judged():
    return _judge(family(seed=1, n_cases=140))


def test_family_covers_every_category(judged):
    cats = {c.category for c, _ in judged["rows"]}
    assert cats == set(CATEGORIES)
    sizes = [c.A.shape[0] for c, _ in judged["rows"]]
    assert min(sizes) == 2 and max(sizes) >= 40
    assert sum(not c.stable for c, _ in judged["rows"]) >= 15
    assert judged["n_clear"] >= 40


def test_adversarial_family_against_exact_reference(judged):
    _check(judged)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [7, 13])
def test_adversarial_family_large(seed):
    _check(_judge(family(seed=seed, n_cases=140)))
