"""``fsf-opt reproduce``: every printed thesis quantity beside the value computed.

Rows of kind ``"exact"`` (Example 1 and the calibrated ABE frequencies) are
judged against half a unit in the last printed decimal; the exit status of the
command is 0 only if all of them pass.  Rows of kind ``"reconstructed"`` (the
ABE gains, modes 3-4 and closed-loop poles) come from a model the thesis does
not fully specify (docs/thesis-notes.md): they are shown with their difference, and
``ok`` is ``None`` (not judged).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from fsf_opt.fractional.expanded import expand
from fsf_opt.fractional.modal import Modes
from fsf_opt.model.problem import Problem, load_problem
from fsf_opt.thesis import values as tv
from fsf_opt.thesis.baseline import BaselineResult, closed_system, transform_baseline

HALF_UNIT = 0.5 * 10.0 ** -tv.DECIMALS
#: Allowance for binary rounding exactly at a printed half-unit boundary.
ROUNDING_SLACK = 1e-9


@dataclass(frozen=True)
class Row:
    """One compared quantity."""

    quantity: str
    thesis: float
    computed: float
    tol: float
    kind: str = "exact"
    note: str = ""

    @property
    def abs_err(self) -> float:
        return abs(self.computed - self.thesis)

    @property
    def rel_err(self) -> float:
        return self.abs_err / abs(self.thesis) if self.thesis != 0 else self.abs_err

    @property
    def ok(self) -> bool | None:
        if self.kind != "exact":
            return None
        return bool(self.abs_err <= self.tol + ROUNDING_SLACK)

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "thesis": self.thesis, "computed": self.computed,
                "rel_err": self.rel_err, "ok": self.ok, "tolerance": self.tol,
                "kind": self.kind, "note": self.note}


def _real_rows(name: str, thesis: Sequence, computed: np.ndarray, *, tol: float = HALF_UNIT,
               kind: str = "exact", note: str = "") -> list[Row]:
    t = np.atleast_1d(np.array(thesis, dtype=complex))
    c = np.atleast_1d(np.asarray(computed, dtype=complex)).reshape(t.shape)
    rows = []
    complex_valued = bool(np.any(t.imag != 0))
    for idx in np.ndindex(t.shape):
        label = name + ("[" + ",".join(str(i + 1) for i in idx) + "]" if t.size > 1 else "")
        parts = (("re", "real"), ("im", "imag")) if complex_valued else (("", "real"),)
        for suffix, attr in parts:
            rows.append(Row(label + (f" ({suffix})" if suffix else ""),
                            float(getattr(t[idx], attr)), float(getattr(c[idx], attr)),
                            tol, kind, note))
    return rows


def _match(printed: Iterable[complex], values: np.ndarray) -> np.ndarray:
    """For each printed value the nearest unused computed one (greedy)."""
    pool = list(np.asarray(values, dtype=complex))
    out = []
    for p in printed:
        j = int(np.argmin([abs(v - p) for v in pool]))
        out.append(pool.pop(j))
    return np.array(out)


def _modal_rows(name: str, printed: dict, rows_norm: dict, modes: Modes,
                note: str = "") -> list[Row]:
    """Compare modal columns, scaled like MATLAB (the entry printed 1.0000 is 1)."""
    out = []
    starts = modes.pair_starts
    # the thesis lists the higher mode (lambda_5) before the lower one (lambda_7)
    for key, mode in (("lambda_5", 1), ("lambda_7", 0)):
        v = modes.vectors[:, starts[mode]]
        r = rows_norm[key]
        v = v / v[r] * printed[key][r]
        out += _real_rows(f"{name} column {key}", printed[key], v, note=note)
    return out


def _propagated_tol(phi: np.ndarray) -> np.ndarray:
    """Tolerance of ``G Phi`` when ``G`` is known to 4 decimals: column sums of |Phi|."""
    return HALF_UNIT + HALF_UNIT * np.sum(np.abs(phi), axis=0)


def _gain_rows(name: str, printed: Sequence, G: np.ndarray, phi: np.ndarray) -> list[Row]:
    """Rows for ``G* = G Phi``, with the tolerance propagated from the printed ``G``."""
    rows = []
    full = G @ phi
    tol = _propagated_tol(phi)
    t = np.array(printed, dtype=float)
    for i, j in np.ndindex(t.shape):
        rows.append(Row(f"{name}[{i + 1},{j + 1}]", float(t[i, j]), float(full[i, j]),
                        float(tol[j]), note="full-precision G; tolerance propagated from "
                        "the 4 printed decimals of G"))
    return rows


def example1_open(problem: Problem, base: BaselineResult) -> list[Row]:
    """Example 1, part 1 (thesis Eq 129-140); ``base`` is the transform baseline."""
    s = problem.structure
    rows = _real_rows("Ex1 omega (after Eq 131)", tv.EX1_OMEGA, s.natural_frequencies())
    from scipy.linalg import eigh

    _, phi = eigh(s.K, s.M)
    shapes = [phi[:, k] / phi[0, k] for k in range(2)]
    rows += _real_rows("Ex1 mode shapes {w}_1, {w}_2", tv.EX1_MODE_SHAPES, np.array(shapes))
    fs = expand(s, problem.n)
    lam = np.linalg.eigvals(fs.A)
    rows += _real_rows("Ex1 lambda_1..8 (after Eq 136)", tv.EX1_LAMBDA, _match(tv.EX1_LAMBDA, lam))
    from fsf_opt.fractional.modal import principal_modes

    modes = principal_modes(fs)
    s_sq = modes.s[[2, 3, 0, 1]]
    rows += _real_rows("Ex1 lambda_5..8^2", tv.EX1_LAMBDA_SQ, s_sq)
    rows += _modal_rows("Ex1 modal matrix", tv.EX1_MODAL, tv.EX1_NORMALISING_ROW, modes,
                        note="col lambda_7 rows 4, 8 corrected from OCR (thesis_values.ERRATA)")
    from fsf_opt.thesis.transforms import transformation

    tr = transformation(modes, fs.state_rows(), fs.rows(base.design.channels))
    rows += _real_rows("Ex1 Phi open loop (after Eq 139)", tv.EX1_PHI, tr.Phi)
    return rows


def example1_closed(problem: Problem, base: BaselineResult) -> list[Row]:
    """Example 1, part 2 (thesis Eq 141-152); ``base`` is the transform baseline."""
    G = base.lqr.G
    rows = _real_rows("Ex1 G (after Eq 145)", tv.EX1_G, G)
    closed = closed_system(problem, base.model, G, problem.n)
    rows += _real_rows("Ex1 closed-loop lambda_1..8 (Eq 149)", tv.EX1_CL_LAMBDA,
                       _match(tv.EX1_CL_LAMBDA, np.linalg.eigvals(closed.A)))
    modes = base.closed_modes
    rows += _real_rows("Ex1 closed-loop lambda_5..8^2 (Eq 150)", tv.EX1_CL_LAMBDA_SQ,
                       modes.s[[2, 3, 0, 1]])
    rows += _modal_rows("Ex1 closed-loop modal matrix", tv.EX1_CL_MODAL,
                        tv.EX1_CL_NORMALISING_ROW, modes)
    rows += _real_rows("Ex1 closed-loop Phi", tv.EX1_CL_PHI, base.transformation.Phi)
    rows += _gain_rows("Ex1 G* (Eq 151)", tv.EX1_G_STAR, G, base.transformation.Phi)
    return rows


def example1_viscoelastic(problem: Problem) -> list[Row]:
    """Example 1, part 3 (thesis Eq 153-162)."""
    base = transform_baseline(problem)
    model = base.model
    om = model.open_modes
    fs = expand(problem.structure, problem.n)
    disp = fs.block(0) * fs.N + np.arange(fs.N)
    starts = om.pair_starts[::-1]          # thesis: mode 2 first
    Pd = om.vectors[np.ix_(disp, starts)]
    sv = om.s[starts]
    rows = _real_rows("Ex1V phi_a (after Eq 155)", tv.EX1V_PHI_A, Pd * sv**2)
    rows += _real_rows("Ex1V phi_v", tv.EX1V_PHI_V, Pd * sv)
    rows += _real_rows("Ex1V phi_d", tv.EX1V_PHI_D, Pd)
    rows += _real_rows("Ex1V C* (Eq 79)", tv.EX1V_C_STAR, model.C)
    rows += _real_rows("Ex1V K* (Eq 80)", tv.EX1V_K_STAR, model.K)
    rows += _real_rows("Ex1V lambda_5..8^2 (Eq 157)", tv.EX1V_LAMBDA_SQ, om.s[[2, 3, 0, 1]])
    G = base.lqr.G
    rows += _real_rows("Ex1V G", tv.EX1V_G, G)
    closed = closed_system(problem, base.model, G, problem.n)
    rows += _real_rows("Ex1V closed-loop lambda_1..8", tv.EX1V_CL_LAMBDA,
                       _match(tv.EX1V_CL_LAMBDA, np.linalg.eigvals(closed.A)))
    modes = base.closed_modes
    rows += _real_rows("Ex1V closed-loop lambda_5..8^2 (Eq 162)", tv.EX1V_CL_LAMBDA_SQ,
                       modes.s[[2, 3, 0, 1]])
    rows += _modal_rows("Ex1V closed-loop modal matrix", tv.EX1V_CL_MODAL,
                        tv.EX1V_CL_NORMALISING_ROW, modes)
    rows += _real_rows("Ex1V closed-loop Phi", tv.EX1V_CL_PHI, base.transformation.Phi)
    rows += _gain_rows("Ex1V G*", tv.EX1V_G_STAR, G, base.transformation.Phi)
    return rows


def example2(problem: Problem) -> list[Row]:
    """Example 2, the ABE beam (thesis Eq 163-203)."""
    s = problem.structure
    om = s.natural_frequencies()
    rows = [Row(f"Ex2 omega_{k + 1} calibrated", tv.EX2_OMEGA[k], float(om[k]),
                0.5 * 10.0 ** -tv.EX2_OMEGA_DECIMALS[k]) for k in range(2)]
    note = "reconstructed model (spacing and springs not printed): not judged"
    rows += [Row(f"Ex2 omega_{k + 3} (Im of Eq 176 pole)", tv.EX2_CL_POLES[k + 2].imag,
                 float(om[k + 2]), 0.0, "reconstructed", note) for k in range(2)]
    tr = transform_baseline(problem)      # LQR -> reduced (Eq 186) -> fractional (Eq 202)
    red = tr.extras["reduced"]
    rows += _real_rows("Ex2 G(9,1:8)", tv.EX2_G9_FIRST8, tr.lqr.G[0, :8], kind="reconstructed",
                       note=note)
    poles = tr.lqr.poles
    poles = np.sort_complex(poles[poles.imag > 0])
    poles = poles[np.argsort(poles.imag)][:4]
    rows += _real_rows("Ex2 closed-loop poles (Eq 176)", tv.EX2_CL_POLES, poles,
                       kind="reconstructed", note=note)
    rows += _real_rows("Ex2 G_R(9,1:8) (Eq 185)", tv.EX2_G_R, red.design.gain[0],
                       kind="reconstructed", note=note)
    from fsf_opt.thesis.lqr import state_space

    A, B = state_space(s.M, s.K, s.D)
    ev = np.linalg.eigvals(A - B @ red.full_gain)
    rows += _real_rows("Ex2 reduced-loop poles (Eq 189)", tv.EX2_CL_POLES,
                       _match(tv.EX2_CL_POLES, ev), kind="reconstructed", note=note)
    rows += _real_rows("Ex2 G*_RE(9,1:8) (Eq 202)", tv.EX2_G_STAR_RE, tr.design.gain[0],
                       kind="reconstructed", note=note)
    return rows


def reproduce() -> list[Row]:
    """All rows, Example 1 (three parts) then Example 2."""
    two = load_problem("two_dof")
    visco = load_problem("two_dof_viscoelastic")
    abe = load_problem("abe_beam")
    base = transform_baseline(two)
    return (example1_open(two, base) + example1_closed(two, base)
            + example1_viscoelastic(visco) + example2(abe))


def format_table(rows: Sequence[Row]) -> str:
    """Plain-text table: quantity, thesis, computed, relative difference, verdict."""
    width = max(len(r.quantity) for r in rows)
    lines = [f"{'quantity':<{width}}  {'thesis':>12}  {'computed':>14}  {'rel diff':>9}  verdict",
             "-" * (width + 52)]
    for r in rows:
        verdict = {True: "ok", False: "FAIL", None: "approx (reconstructed model)"}[r.ok]
        lines.append(f"{r.quantity:<{width}}  {r.thesis:>12.6g}  {r.computed:>14.8g}  "
                     f"{r.rel_err:>9.2e}  {verdict}")
    n_exact = sum(r.kind == "exact" for r in rows)
    n_ok = sum(r.ok is True for r in rows)
    lines.append("-" * (width + 52))
    lines.append(f"{n_ok} of {n_exact} judged values agree to the printed digits; "
                 f"{len(rows) - n_exact} reconstructed-model values shown for comparison")
    return "\n".join(lines)
