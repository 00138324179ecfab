"""Background builds of compiled functions: the stand-in, the switch to the compiled code,
a failed build's fallback, one build per artifact across processes."""

import os
import pickle
import warnings

import casadi as ca
import numpy as np
import pytest

from paraswarm import codegen
from paraswarm.codegen import Evaluator, compiled, wait_builds

pytestmark = pytest.mark.skipif(not codegen.codegen_enabled(), reason="no C compiler")


@pytest.fixture
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("PARASWARM_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "_warned", False)
    monkeypatch.setattr(codegen, "_NICE", 0)  # on a busy machine a nice-d build waits its turn
    monkeypatch.setattr(codegen, "_builds", {})  # not the builds of tests before (wait_builds waits for all)
    return tmp_path


def _fun(name):
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(ca.sin(x[0]) * x[1] + x[2] ** 2, ca.exp(-x[2]) / (1 + x[0] ** 2), ca.atan2(x[1], x[0]))
    return ca.Function(name, [x], [y, ca.jacobian(y, x)])


def _sos(path):
    return sorted(p.name for p in path.glob("*.so"))


def test_background_build_stands_in_then_switches_to_the_compiled_code(cache):
    f = _fun("paraswarm_bg_fn")
    g = compiled(f, background=True)
    assert isinstance(g, ca.Function) and g.class_name() == "SXFunction"  # interpreted while the build runs
    assert _sos(cache) == []
    ev, mapped = Evaluator(g), Evaluator(g.map(4))
    rng = np.random.default_rng(7)
    X = rng.normal(size=(3, 4))
    before = [ev(X[:, 0]), mapped(X)]
    assert codegen.pending_builds() == 1
    assert wait_builds(timeout=120) and codegen.pending_builds() == 0
    assert _sos(cache) and not list(cache.glob(".build-*"))  # published, its work directory removed
    after = [ev(X[:, 0]), mapped(X)]
    assert ev.fun.class_name() == "External" and mapped.fun.class_name() == "Map"
    for b, a in zip(before, after):
        for u, v in zip(b, a):
            np.testing.assert_array_equal(u, v)  # the same values (to the bit on this machine)
    for u, v in zip(g(X[:, 1]), f(X[:, 1])):  # a direct call of the stand-in, now compiled
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))
    assert compiled(f, background=True).class_name() == "External"  # from now on a cache hit
    for u, v in zip(pickle.loads(pickle.dumps(Evaluator(g)))(X[:, 2]), f(X[:, 2])):
        np.testing.assert_array_equal(u, np.asarray(v))


def test_codegen_wait_makes_a_background_build_one_waited_for(cache, monkeypatch):
    monkeypatch.setenv("PARASWARM_CODEGEN_WAIT", "1")
    g = compiled(_fun("paraswarm_waited_fn"), background=True)
    assert g.class_name() == "External" and len(_sos(cache)) == 1 and codegen.pending_builds() == 0


def test_a_failed_build_warns_and_keeps_the_interpreted_function(cache, monkeypatch):
    cc = cache / "broken-cc"
    cc.write_text("#!/bin/sh\necho 'broken-cc: cannot compile' >&2\nexit 3\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    f = _fun("paraswarm_failing_fn")
    with pytest.warns(UserWarning, match="compilation failed.*cannot compile"):
        assert compiled(f) is f  # waited for: the interpreted function itself
    monkeypatch.setattr(codegen, "_warned", False)
    g = compiled(_fun("paraswarm_failing_bg_fn"), background=True)
    ev = Evaluator(g)
    x = [0.1, 0.2, 0.3]
    with pytest.warns(UserWarning, match="compilation failed"):
        done = wait_builds(timeout=120)
    assert done
    assert ev.fun.class_name() == "SXFunction" and _sos(cache) == []
    for u, v in zip(ev(x), f(x)):
        np.testing.assert_array_equal(u, np.asarray(v))


@pytest.mark.skipif(codegen.fcntl is None, reason="no advisory file locks")
def test_one_build_per_artifact_and_an_abandoned_one_is_taken_over(cache):
    """While another process holds an artifact's lock (builds it) none is started here;
    when the lock is released without the artifact (that build died), this process builds it."""
    f = _fun("paraswarm_locked_fn")
    compiled(f, background=True)  # the artifact's name: from a first build, then removed
    assert wait_builds(timeout=120)
    so = cache / _sos(cache)[0]
    so.unlink()
    codegen._builds.clear()
    fd = os.open(str(so) + ".lock", os.O_RDWR | os.O_CREAT)
    codegen.fcntl.flock(fd, codegen.fcntl.LOCK_EX)
    try:
        g = compiled(f, background=True)
        assert g.class_name() == "SXFunction" and not list(cache.glob(".build-*"))  # no build started here
        assert not wait_builds(timeout=0.6) and not so.exists()
    finally:
        os.close(fd)  # the holder ends without publishing
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert wait_builds(timeout=120)
    ev = Evaluator(g)
    for u, v in zip(ev([1.0, 2.0, 3.0]), f([1.0, 2.0, 3.0])):
        np.testing.assert_array_equal(u, np.asarray(v))
    assert so.exists() and ev.fun.class_name() == "External"
