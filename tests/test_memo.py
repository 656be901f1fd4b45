"""fsf_opt._memo.PerProblem: values are returned only for the very object they were
computed from, per extra key, and the cache empties itself at its size."""

from types import SimpleNamespace

from fsf_opt._memo import PerProblem


def test_hit_only_for_the_same_object_and_extra_key():
    cache = PerProblem(4)
    a, twin = SimpleNamespace(x=1), SimpleNamespace(x=1)
    assert cache.put(a, "A") == "A"
    assert cache.get(a) == "A" and cache.get(twin) is None
    assert cache.get(a, "cut") is None
    cache.put(a, "A-cut", "cut")
    assert cache.get(a, "cut") == "A-cut" and cache.get(a) == "A"


def test_empties_at_its_size():
    cache = PerProblem(2)
    objs = [object() for _ in range(3)]
    for k, o in enumerate(objs):
        cache.put(o, k)
    assert cache.get(objs[0]) is None and cache.get(objs[2]) == 2
    cache.clear()
    assert cache.get(objs[2]) is None
