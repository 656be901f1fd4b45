r"""Gershgorin counting for groups of disks isolated by one scaling.

:mod:`verification.box._robust_box` isolates single disks: under ``D = diag(t, .., 1 (at
i), .., t)`` disk ``i`` shrinks to ``t r_i``.  Coincident or very close eigenvalues
(the identical Oustaloup filters of two sensors give *equal* filter poles in the
realised loop) can never be isolated one by one.  Here a **group** ``C`` of disks is
isolated together: with ``d_j = 1`` on ``C`` and ``t`` elsewhere (``0 < t <= 1``) the
Gershgorin disks of ``D^-1 B D`` have radii

.. math:: \rho_i = \sum_{j \in C, j \ne i} O_{ij} + t \sum_{j \notin C} O_{ij}
          \quad (i \in C), \qquad
          r_m + (1/t - 1) \sum_{j \in C} O_{mj} \quad (m \notin C),

(``O`` bounds ``|B_ij|`` on the whole box).  If every disk of ``C`` is disjoint from
every disk outside, the union of the ``C`` disks holds exactly ``|C|`` eigenvalues
(Gershgorin's counting theorem, Horn & Johnson 1985, Thm 6.1.1, for every ``q`` of the
box).  A plain component ``P`` (:func:`~verification.box._robust_box.analyse_box`) is
accounted for when it is partitioned into groups that are all isolated and whose shrunk
unions are pairwise disjoint: they then hold ``|P|`` distinct eigenvalues, and since
``rho_i <= r_i`` they lie in ``P``'s union, which holds exactly ``|P|`` -- so every
eigenvalue of ``P`` lies in a shrunk disk.  The groups for a given ``t`` are the
connected components of the graph "disks ``i``, ``j`` still touch when both radii are
scaled by ``t``" (any partition is valid; this one keeps close eigenvalues together).

Only the speed of the computation differs from the plain loops over the partitions and
scalings: the touch graphs are nested (``t`` decreasing), so a graph with as many edges
as the previous one is the same graph and gives the same partition (skipped, as is a
partition equal to the previous one, or a result equal to one already kept), and a graph
without edges gives singleton groups, each isolated exactly as by the single-disk
scalings of :func:`~verification.box._robust_box.analyse_box` (``T_GROUPS`` is a subset of
its grid, so those radii are at most these), which then account for every component
these would: such partitions, and every later one, are not returned.  The scalings of
one partition are tested together (one array over ``T_GROUPS``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Scalings tried for the groups.
T_GROUPS = (0.3, 0.1, 0.03, 0.01, 1e-3, 1e-4, 1e-5, 1e-6)


@dataclass(frozen=True)
class GroupIsolation:
    """One partition (groups of the disks that touch at ``t`` times their radii): the
    shrunk radii ``rad`` (each group under the smallest scaling of :data:`T_GROUPS` that
    isolates it; ``inf`` if none) and, per plain component, whether its groups account
    for all of its eigenvalues."""

    t: float
    rad: np.ndarray
    comp_ok: np.ndarray


def components(adj: np.ndarray) -> tuple[int, np.ndarray]:
    """``(count, labels)``: the connected components of the undirected graph with the
    boolean adjacency ``adj`` (an edge if ``adj[i, j]`` or ``adj[j, i]``), numbered in
    the order of their least vertex, as :func:`scipy.sparse.csgraph.connected_components`
    numbers them (without building a sparse matrix: the graphs here are small and dense
    arrays).  Every vertex takes the least label among itself and its neighbours, then
    the label of its label (pointer jumping), until nothing changes: labels are always
    vertices of the same component, and a fixed point is constant on each component,
    hence its least vertex."""
    n = adj.shape[0]
    lab = np.arange(n)
    if not adj.any():
        return n, lab
    adj = adj | adj.T
    while True:
        new = np.minimum(lab, np.where(adj, lab[None, :], n).min(axis=1))
        new = new[new]
        if np.array_equal(new, lab):
            break
        lab = new
    _, labels = np.unique(lab, return_inverse=True)
    return int(labels.max()) + 1, labels


def group_isolations(O: np.ndarray, r: np.ndarray, d: np.ndarray, labels: np.ndarray
                     ) -> list[GroupIsolation]:
    """The group isolations (module docstring) that account for at least one plain
    component with more than one disk.

    ``O`` bounds the off-diagonal entries, ``r`` its row sums, ``d[i, j]`` a lower bound
    of the distance between the centre sets of ``i`` and ``j`` and ``labels`` the plain
    components."""
    n = r.size
    ncomp = int(labels.max()) + 1 if n else 0
    multi = np.bincount(labels, minlength=ncomp) > 1
    if not multi.any():
        return []
    same_plain = labels[:, None] == labels[None, :]
    rr = r[:, None] + r[None, :]
    out, edges, prev = [], -1, None
    for tp in T_GROUPS:                      # the partition: disks that touch at tp r
        close = d <= tp * rr
        np.fill_diagonal(close, False)
        count = int(np.count_nonzero(close))
        if count == 0:                       # singletons from here on (module docstring)
            break
        if count == edges:                   # the same graph: the same partition
            continue
        edges = count
        ng, g = components(close)
        if prev is not None and np.array_equal(g, prev):
            continue
        prev = g
        rad = _group_radii(O, r, d, g, ng)
        other = g[:, None] != g[None, :]
        clash = other & same_plain & (d <= rad[:, None] + rad[None, :])
        bad = ~(np.isfinite(rad) & ~np.any(clash, axis=1))
        comp_ok = multi & (np.bincount(labels, weights=bad, minlength=ncomp) == 0)
        if comp_ok.any() and not any(np.array_equal(rad, o.rad)
                                     and np.array_equal(comp_ok, o.comp_ok) for o in out):
            out.append(GroupIsolation(t=float(tp), rad=rad, comp_ok=comp_ok))
    return out


def _group_radii(O: np.ndarray, r: np.ndarray, d: np.ndarray, g: np.ndarray, ng: int
                 ) -> np.ndarray:
    """Radii of the disks of each group ``g`` under the smallest scaling of
    :data:`T_GROUPS` that isolates the group (``inf`` if none)."""
    n = r.size
    member = np.zeros((n, ng))
    member[np.arange(n), g] = 1.0
    Og = O @ member                          # Og[m, C] = sum_{j in C} O_mj
    inner = Og[np.arange(n), g]
    into_T = Og[:, g].T                      # [i, m] = sum_{j in C(i)} O_mj
    other = g[:, None] != g[None, :]         # [i, m]: m outside the group of i
    t = np.asarray(T_GROUPS)[:, None]
    rad_t = inner + t * (r - inner)          # (scaling, disk)
    sep = d > rad_t[:, :, None] + r[None, None, :] + (1.0 / t - 1.0)[:, :, None] * into_T
    fail = np.any(~sep & other, axis=2)      # (scaling, disk): touches a disk outside
    iso = (fail.astype(float) @ member == 0)[:, g]   # (scaling, disk): its group isolated
    last = iso.shape[0] - 1 - np.argmax(iso[::-1], axis=0)   # the smallest t isolating
    return np.where(iso.any(axis=0), rad_t[last, np.arange(n)], np.inf)
