"""The realised loop with identical channel filters merged (``fsf_opt.realised.merged``).

The eigenvalues of the full realised loop are those of the merged loop plus each merged
group's filter poles, ``k - m`` times (``k`` channels of one filter, ``m`` actuators); the
merged loop is what the robust box certificate of the realised loop works on.
"""

from __future__ import annotations

import numpy as np
import pytest

from fsf_opt.fractional.design import Design
from fsf_opt.model.problem import load_problem
from fsf_opt.realised.evaluate import realised_loop
from fsf_opt.realised.merged import merged_loop
from fsf_opt.realised.variants import with_realisation

ORDERS = ("0", "1/2", "1", "3/2")


def _match(a: np.ndarray, b: np.ndarray, rtol: float) -> float:
    """Largest relative distance from each of ``a`` to its partner in ``b`` (greedy)."""
    b = list(b)
    worst = 0.0
    for x in sorted(a, key=lambda z: (z.real, z.imag)):
        d = np.abs(np.array(b) - x)
        j = int(np.argmin(d))
        worst = max(worst, d[j] / max(1.0, abs(x)))
        b.pop(j)
    return worst


@pytest.mark.parametrize("name, sensors, rolloff", [
    ("two_dof", ("w1", "w2"), None),
    ("two_dof_viscoelastic", ("w1", "w2"), None),
    ("abe_beam", ("y5", "y11"), None),
    ("abe_beam", ("y3", "y7"), "1e5,2"),
])
def test_spectrum_is_merged_plus_dropped_filter_poles(name, sensors, rolloff):
    p = load_problem(name)
    if rolloff:
        p = with_realisation(p, rolloff=rolloff)
    chans = [(s, o) for s in sensors for o in ORDERS]
    m = p.structure.n_inputs
    rng = np.random.default_rng(len(name))
    d = Design(problem=name, method="user", channels=chans,
               gain=rng.normal(size=(m, len(chans))).tolist())
    full = np.linalg.eigvals(realised_loop(p, d.channels).closed(d.gain))
    ml = merged_loop(p, d.channels, d.gain)
    assert ml.A.shape[0] + ml.dropped.size == full.size
    assert np.all(ml.dropped < 0)
    rtol = 1e-6 if rolloff else 1e-9        # repeated poles of the full loop: sqrt(eps)
    merged = np.concatenate([np.linalg.eigvals(ml.A), ml.dropped])
    assert _match(merged, full, rtol) < rtol
    # the control is the same function of the plant state
    plant_u = -np.asarray(d.gain) @ realised_loop(p, d.channels).C[:, :ml.n_plant]
    np.testing.assert_allclose(ml.U[:, :ml.n_plant], plant_u, rtol=1e-12, atol=1e-12)


def test_nothing_merged_when_channels_do_not_outnumber_actuators():
    p = load_problem("two_dof")              # two actuators
    d = Design(problem="two_dof", method="user", channels=[("w1", "1/2"), ("w2", "1/2")],
               gain=[[1.0, 0.5], [-0.3, 2.0]])
    ml = merged_loop(p, d.channels, d.gain)
    np.testing.assert_array_equal(ml.A, realised_loop(p, d.channels).closed(d.gain))
    assert ml.dropped.size == 0
