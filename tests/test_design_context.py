"""fsf_opt.realised.context: one design context per problem object, each value built once,
handed to every stage of a design run (and dropped with its problem)."""

from __future__ import annotations

import collections
import gc
import json

import numpy as np
import pytest

from fsf_opt.fractional.expanded import Channel
from fsf_opt.model.problem import load_problem
from fsf_opt.realised import context as ctx_mod
from fsf_opt.realised.context import context, derive
from fsf_opt.realised.variants import with_realisation


def test_one_context_per_problem_object():
    p, q = load_problem("two_dof"), load_problem("two_dof")
    assert context(p) is context(p) and context(q) is not context(p)
    assert context(p).plant is context(p).plant and context(p).lqr is context(p).lqr
    chans = (Channel("w1", 0), Channel("w2", 1))
    assert context(p).loop(chans) is context(p).loop(list(chans))
    assert context(p).loop(chans) is not context(p).loop(chans[:1])


def test_everything_handed_out_is_read_only(two_dof):
    c = context(two_dof)
    loop = c.loop((Channel("w1", 0),))
    for arr in (c.plant.A, c.plant.B, *c.weights, loop.A, loop.B, loop.C, loop.Q, loop.X0):
        with pytest.raises(ValueError, match="read-only"):
            arr[0, 0] = 1.0


def test_context_goes_with_its_problem():
    p = load_problem("two_dof")
    key = id(p)
    _ = context(p).lqr
    assert key in ctx_mod._REGISTRY
    del p
    gc.collect()
    assert key not in ctx_mod._REGISTRY


def test_another_realisation_shares_the_plant_unless_viscoelastic(two_dof, two_dof_visco):
    q = with_realisation(two_dof, None, two_dof.sections + 3)
    assert context(q).plant is context(two_dof).plant
    assert context(q).lqr is context(two_dof).lqr
    v = with_realisation(two_dof_visco, None, two_dof_visco.sections + 3)
    assert context(v).plant is not context(two_dof_visco).plant   # the pad filters differ
    assert context(v).plant.n != context(two_dof_visco).plant.n
    other_weight = derive(two_dof, load_problem("two_dof"))          # another structure object
    assert context(other_weight).plant is not context(two_dof).plant


def test_index_is_one_solve_per_gain(monkeypatch, two_dof):
    from fsf_opt.thesis.baseline import transform_baseline

    d = transform_baseline(two_dof).design
    calls = []
    orig = ctx_mod.closed_loop_cost
    monkeypatch.setattr(ctx_mod, "closed_loop_cost",
                        lambda *a, **k: calls.append(1) or orig(*a, **k))
    p = load_problem("two_dof")
    a = context(p).index(d.channels, d.gain)
    assert context(p).index(d.channels, np.array(d.gain).tolist()) is a and len(calls) == 1
    b = context(p).index(d.channels, 1.001 * np.asarray(d.gain))
    assert len(calls) == 2 and b.J != a.J and a.P is None
    with pytest.raises(Exception, match="shape"):
        context(p).index(d.channels, np.ones((3, 3)))


def _count_builds(monkeypatch):
    """Wrap the builders of a design run: a counter of calls and the (problem, channels)
    keys of every realised loop and ideal loop built."""
    from fsf_opt._linalg import digest
    from fsf_opt.optimise import ideal_margin

    counts, keys = collections.Counter(), collections.defaultdict(list)

    def wrap(mod, name, key=None):
        orig = getattr(mod, name)

        def counted(*args, **kwargs):
            counts[name] += 1
            if key is not None:
                keys[name].append(key(*args))
            return orig(*args, **kwargs)
        monkeypatch.setattr(mod, name, counted)

    wrap(ctx_mod, "realised_plant")
    wrap(ctx_mod, "_solve_lqr")
    wrap(ctx_mod, "closed_loop_cost", key=lambda A, B, C, F, *_: digest(A, B, C, F))
    wrap(ctx_mod, "build_loop", key=lambda problem, plant, channels, *_: (id(problem), channels))
    wrap(ideal_margin, "IdealLoop", key=lambda problem, channels: (id(problem), channels))
    return counts, keys


@pytest.mark.parametrize("name", ["two_dof", pytest.param("abe_beam", marks=pytest.mark.slow)])
def test_a_design_run_builds_the_plant_and_solves_the_care_once(monkeypatch, tmp_path,
                                                                name):
    """``fsf-opt design NAME --method nlp``: the realised plant is built and its CARE solved
    once (every realisation of these elastic plants has the same plant), no realised or
    ideal loop is built twice for one problem and channel set, and no index of a loop and
    gain is solved twice."""
    from fsf_opt.commands.cli import main

    counts, keys = _count_builds(monkeypatch)
    gc.collect()
    before = set(ctx_mod._REGISTRY)
    assert main(["design", name, "--method", "nlp", "--out", str(tmp_path / "d"),
                 "--quiet"]) == 0
    gc.collect()
    assert set(ctx_mod._REGISTRY) <= before      # the run's contexts went with its problems
    assert json.loads((tmp_path / "d" / "design.json").read_text())["objective"]["ratio"] > 1
    assert counts["realised_plant"] == 1 and counts["_solve_lqr"] == 1
    for kind in ("build_loop", "IdealLoop", "closed_loop_cost"):
        assert keys[kind] and len(set(keys[kind])) == len(keys[kind]), kind


def test_viscoelastic_realisations_each_build_their_plant(monkeypatch, two_dof_visco):
    counts, _ = _count_builds(monkeypatch)
    p = load_problem("two_dof_viscoelastic")
    q = with_realisation(p, None, p.sections + 2)
    for prob in (p, q, p, q):
        _ = context(prob).lqr
    assert counts["realised_plant"] == 2 and counts["_solve_lqr"] == 2


def test_loops_are_kept_up_to_their_byte_budget(monkeypatch):
    p = load_problem("two_dof")
    one, two = (Channel("w1", 0),), (Channel("w2", 0),)
    first = context(p).loop(one)
    monkeypatch.setattr(ctx_mod, "LOOP_BYTES", 0)
    assert context(p).loop(two) is not first          # the budget keeps only the newest
    assert context(p).loop(one) is not first          # so the first was dropped: rebuilt
    np.testing.assert_array_equal(context(p).loop(one).A, first.A)


def test_threads_asking_at_once_build_once():
    import threading
    import time

    c = context(load_problem("two_dof"))
    builds = []

    def slow():
        builds.append(1)
        time.sleep(0.05)
        return object()
    got = []
    threads = [threading.Thread(target=lambda: got.append(c.remember("x", slow)))
               for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(builds) == 1 and len(got) == 3 and len({id(g) for g in got}) == 1


def test_a_derived_problem_keeps_no_context_alive():
    """The screening realisation is kept by its parent's context and shares its plant: once
    the parent problem is gone both contexts are (no reference cycle through the
    registry)."""
    from fsf_opt.optimise.selection import screening_problem

    p = load_problem("abe_beam")
    s = screening_problem(p)
    assert s is not p and context(s).plant is context(p).plant
    keys = {id(p), id(s)}
    del p, s
    gc.collect()
    assert not keys & set(ctx_mod._REGISTRY)


def test_the_design_model_is_one_object_per_problem(tmp_path):
    from fsf_opt.optimise.methods import design_model_of
    from problems import PROBLEM_DIR

    path = tmp_path / "beam.toml"
    path.write_text((PROBLEM_DIR / "cantilever_beam.toml").read_text()
                    + "\n[design_model]\nmodes = 16\n")
    p = load_problem(str(path))
    model = design_model_of(p)
    assert model is design_model_of(p) and model.structure.n_dof < p.structure.n_dof
    assert design_model_of(load_problem(str(path))) is not model


def test_a_finalizer_run_inside_the_registry_lock_does_not_hang():
    """Any allocation inside :func:`context` may run a garbage collection, and with it the
    finalizer of another problem's context, in the same thread and under the registry lock
    (a CI run hung there on a plain lock).  The lock must let that thread in again."""
    import threading

    def inside_the_lock():
        with ctx_mod._REGISTRY_LOCK:
            doomed = load_problem("two_dof")
            ctx_mod.context(doomed)
            del doomed
            gc.collect()                                  # its finalizer runs here
            ctx_mod.context(load_problem("two_dof"))

    worker = threading.Thread(target=inside_the_lock, daemon=True)
    worker.start()
    worker.join(timeout=60)
    assert not worker.is_alive(), "the registry lock deadlocked against its own finalizer"
