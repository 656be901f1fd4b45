"""Generate the shipped ``frame`` problem: a multi-storey, multi-bay steel portal frame.

Euler-Bernoulli frame elements (axial + bending, consistent mass) on a 2-D grid
of columns and floor beams, clamped at the base.  Every column (one storey) and
every beam (one bay) is split into ``--segments`` elements.  Each free node has
the DOFs ``x`` (horizontal), ``y`` (vertical) and ``rz`` (rotation).  The floor
beams carry a non-structural slab mass.  Writes, into ``--out``:

``M.mtx``, ``K.mtx``
    Mass and stiffness in symmetric-storage Matrix Market (lower triangle only).
``D.mtx``
    Actuator map (general Matrix Market): horizontal forces at the roof and at
    mid-height, both on the left column.
``dof_labels.txt``
    One DOF label per line: ``J<floor>.<column>_<dir>`` at joints,
    ``C<column>.<floor>.<k>_<dir>`` along columns (``k``-th node above floor),
    ``B<floor>.<bay>.<k>_<dir>`` along beams.

Run ``python scripts/make_frame.py`` from the repository root to regenerate
``problems/frame/``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse as sp

# steel; columns HEB 300, beams IPE 400 (A in m^2, I in m^4); SI units throughout
E = 210e9
RHO = 7850.0
COLUMN = {"A": 1.491e-2, "I": 2.517e-4}
BEAM = {"A": 8.446e-3, "I": 2.313e-4}
SLAB = 1500.0          # non-structural slab mass carried by each floor beam, kg/m


def element_matrices(L: float, EA: float, EI: float, m: float, c: float, s: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Global 6x6 stiffness and consistent mass of a 2-D frame element.

    Parameters
    ----------
    L, EA, EI, m
        Length, axial and bending stiffness, mass per unit length.
    c, s
        Direction cosines of the element axis.

    Returns
    -------
    k, mass
        Matrices on the DOFs ``(x1, y1, rz1, x2, y2, rz2)``.
    """
    a, b = EA / L, EI / L**3
    k = np.array([
        [a, 0, 0, -a, 0, 0],
        [0, 12 * b, 6 * L * b, 0, -12 * b, 6 * L * b],
        [0, 6 * L * b, 4 * L**2 * b, 0, -6 * L * b, 2 * L**2 * b],
        [-a, 0, 0, a, 0, 0],
        [0, -12 * b, -6 * L * b, 0, 12 * b, -6 * L * b],
        [0, 6 * L * b, 2 * L**2 * b, 0, -6 * L * b, 4 * L**2 * b]])
    ma, mb = m * L / 6, m * L / 420
    mass = np.array([
        [2 * ma, 0, 0, ma, 0, 0],
        [0, 156 * mb, 22 * L * mb, 0, 54 * mb, -13 * L * mb],
        [0, 22 * L * mb, 4 * L**2 * mb, 0, 13 * L * mb, -3 * L**2 * mb],
        [ma, 0, 0, 2 * ma, 0, 0],
        [0, 54 * mb, 13 * L * mb, 0, 156 * mb, -22 * L * mb],
        [0, -13 * L * mb, -3 * L**2 * mb, 0, -22 * L * mb, 4 * L**2 * mb]])
    T3 = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
    T = np.kron(np.eye(2), T3)
    return T.T @ k @ T, T.T @ mass @ T


def frame_mesh(storeys: int, bays: int, segments: int, height: float, span: float
               ) -> tuple[np.ndarray, list[str], list[tuple[int, int, str]]]:
    """Nodes, node names and elements ``(i, j, "column"|"beam")`` of the frame.

    Node 0 .. bays are the clamped base joints.
    """
    xy: list[tuple[float, float]] = []
    names: list[str] = []
    joint: dict[tuple[int, int], int] = {}

    def add(x: float, y: float, name: str) -> int:
        xy.append((x, y))
        names.append(name)
        return len(xy) - 1

    for c in range(bays + 1):
        joint[0, c] = add(c * span, 0.0, f"J0.{c + 1}")
    elems: list[tuple[int, int, str]] = []
    for f in range(1, storeys + 1):
        for c in range(bays + 1):           # columns of storey f
            prev = joint[f - 1, c]
            for k in range(1, segments):
                node = add(c * span, (f - 1 + k / segments) * height, f"C{c + 1}.{f - 1}.{k}")
                elems.append((prev, node, "column"))
                prev = node
            joint[f, c] = add(c * span, f * height, f"J{f}.{c + 1}")
            elems.append((prev, joint[f, c], "column"))
        for c in range(bays):               # beams of floor f
            prev = joint[f, c]
            for k in range(1, segments):
                node = add((c + k / segments) * span, f * height, f"B{f}.{c + 1}.{k}")
                elems.append((prev, node, "beam"))
                prev = node
            elems.append((prev, joint[f, c + 1], "beam"))
    return np.array(xy), names, elems


def assemble(xy: np.ndarray, elems: list[tuple[int, int, str]]) -> tuple[sp.csr_array,
                                                                         sp.csr_array]:
    """Global sparse ``K`` and ``M`` on all ``3 * len(xy)`` DOFs (no supports)."""
    rows, cols, kv, mv = [], [], [], []
    for i, j, kind in elems:
        sec = COLUMN if kind == "column" else BEAM
        d = xy[j] - xy[i]
        L = float(np.hypot(*d))
        m = RHO * sec["A"] + (SLAB if kind == "beam" else 0.0)
        ke, me = element_matrices(L, E * sec["A"], E * sec["I"], m, d[0] / L, d[1] / L)
        dofs = np.r_[3 * i:3 * i + 3, 3 * j:3 * j + 3]
        rows.append(np.repeat(dofs, 6))
        cols.append(np.tile(dofs, 6))
        kv.append(ke.ravel())
        mv.append(me.ravel())
    n = 3 * len(xy)
    r, c = np.concatenate(rows), np.concatenate(cols)
    K = sp.coo_array((np.concatenate(kv), (r, c)), shape=(n, n)).tocsr()
    M = sp.coo_array((np.concatenate(mv), (r, c)), shape=(n, n)).tocsr()
    return K, M


def build(storeys: int, bays: int, segments: int, height: float, span: float) -> dict:
    """The clamped frame: ``K``, ``M``, ``D`` (sparse), DOF and actuator labels."""
    xy, names, elems = frame_mesh(storeys, bays, segments, height, span)
    K, M = assemble(xy, elems)
    free = np.arange(3 * (bays + 1), 3 * len(xy))        # clamp the base joints
    K, M = K[free][:, free], M[free][:, free]
    labels = [f"{names[d // 3]}_{('x', 'y', 'rz')[d % 3]}" for d in free]
    acts = [f"J{storeys}.1_x", f"J{max(1, storeys // 2)}.1_x"]
    D = sp.lil_array((len(free), len(acts)))
    for j, a in enumerate(acts):
        D[labels.index(a), j] = 1.0
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)
    return {"K": K.tocsr(), "M": M.tocsr(), "D": D.tocsr(), "dof_labels": labels,
            "actuator_labels": [f"F_{a}" for a in acts]}


def write(model: dict, out: Path) -> None:
    """Write ``M.mtx``, ``K.mtx`` (symmetric storage), ``D.mtx`` and ``dof_labels.txt``."""
    out.mkdir(parents=True, exist_ok=True)
    for key in ("M", "K"):
        scipy.io.mmwrite(out / f"{key}.mtx", sp.tril(model[key]).tocoo(), symmetry="symmetric",
                         precision=16, comment=f"frame {key}, SI units (scripts/make_frame.py)")
    scipy.io.mmwrite(out / "D.mtx", model["D"].tocoo(), comment="frame actuator map")
    (out / "dof_labels.txt").write_text("\n".join(model["dof_labels"]) + "\n")


def main(argv: list[str] | None = None) -> int:
    """Command line: build the frame and write its files."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--storeys", type=int, default=10)
    p.add_argument("--bays", type=int, default=4)
    p.add_argument("--segments", type=int, default=8, help="elements per column and per beam")
    p.add_argument("--height", type=float, default=3.5, help="storey height, m")
    p.add_argument("--span", type=float, default=6.0, help="bay width, m")
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "problems" / "frame"))
    a = p.parse_args(argv)
    model = build(a.storeys, a.bays, a.segments, a.height, a.span)
    write(model, Path(a.out))
    print(f"wrote {a.out}: {model['M'].shape[0]} DOFs, {model['K'].nnz} stiffness non-zeros")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
