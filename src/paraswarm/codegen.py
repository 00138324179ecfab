"""Compile CasADi functions to C shared objects, cached on disk, with a fallback.

The interpreted CasADi virtual machine is convenient but several times slower than
generated C. :func:`compiled` generates C for a function, builds it with the system C
compiler and loads it back as a ``casadi.external``; the artifact is cached under
``$PARASWARM_CACHE`` (default ``~/.cache/paraswarm``) keyed by a hash of the function's
serialised expression graph (deterministic, and about three times cheaper than
generating its C source), the CasADi version and the compiler flags, so it is built once
per machine, not on every run.

A build is a process of its own: a Python interpreter that generates the C from the
serialised function, runs the compiler and publishes the shared object into the cache
with a rename, so concurrent processes never load a half-written file. A lock per
artifact has one process build it while the others (``--jobs`` and campaign workers, a
second run) wait for it or go on without it. ``compiled(fun)`` waits for the build;
``compiled(fun, background=True)`` returns at once a stand-in that evaluates ``fun``
interpreted and switches to the compiled code once it is published (at a call, or at
an :class:`Evaluator`'s call); its build runs ``nice``-d beside the program, the builds
of several functions at once. A build carries on when the process that started it ends
first, so that the next run finds it; Ctrl-C in the terminal ends it too.

What the user gets from a stand-in: the interpreted and the compiled function evaluate
the same operations in the same order, so they agree to rounding, and to the bit where
the compiler contracts no multiply-adds (``-O2`` on x86-64 does not). The flight is
then the same, flown more slowly until the builds finish, with one exception: the
NMPC's wall-clock limit (``nmpc.max_time_s``, 0.5 s a solve) sees the slower
interpreted solves (about five times the compiled ones), and a solve cut short there,
as on a heavily loaded machine, makes another flight. ``PARASWARM_CODEGEN_WAIT=1``
makes every build one that is waited for (the first run then flies only compiled code,
as every later one). A warm cache holds the same artifacts under the same keys, built
with the same flags, whether they were built waiting or in the background.

Without a working compiler, or with ``PARASWARM_NO_CODEGEN=1``, the interpreted
function is returned unchanged (same results, slower) and a single warning says so; a
failed build warns the same way and leaves the interpreted function in use.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

try:
    import fcntl
except ImportError:  # pragma: no cover - no advisory locks: every process builds its own
    fcntl = None

__all__ = ["compiled", "cache_dir", "codegen_enabled", "build_time_s", "wait_builds", "pending_builds", "Evaluator"]

_CFLAGS = ["-O2", "-shared", "-fPIC"]
_NICE = 10  # a background build's niceness increment: the flight keeps its core
_POLL_S = 0.25  # a stand-in looks for its build's artifact at most this often
_warned = False
_build_s = 0.0  # seconds this process waited for C generation and compilation
_builds: dict[str, _Build] = {}  # by artifact path: this process's builds

# The build process: casadi only (no paraswarm import), so it starts in well under a
# second; it generates the C file from the serialised function, compiles it and
# publishes the shared object with a rename. The lock it inherited is released when it
# exits, however it exits. The compiler runs in a session of its own that the build
# process ends with itself (Ctrl-C, SIGTERM, SIGHUP), so no compiler outlives it.
_BUILDER = r"""
import os, shutil, signal, subprocess, sys
work, name, target, lock, cmd = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
cc = None

def stop(signum, frame):
    raise SystemExit(128 + signum)

signal.signal(signal.SIGTERM, stop)
signal.signal(signal.SIGHUP, stop)
try:
    try:
        os.nice(int(os.environ.get("PARASWARM_BUILD_NICE", "0")))
    except OSError:
        pass
    import casadi as ca
    with open(os.path.join(work, "function.casadi"), encoding="utf-8") as fh:
        fun = ca.Function.deserialize(fh.read())
    cg = ca.CodeGenerator(name + ".c", {"with_header": False})
    cg.add(fun)
    cg.generate(work + os.sep)
    so = os.path.join(work, name + ".so")
    cc = subprocess.Popen([*cmd, os.path.join(work, name + ".c"), "-o", so, "-lm"], stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace",
                          start_new_session=True)
    out = cc.communicate()[0]
    if cc.returncode != 0:
        sys.stderr.write(f"{cmd[0]} exited with {cc.returncode}: {out[:1000]}")
        sys.exit(1)
    os.replace(so, target)
    try:
        os.unlink(lock)
    except OSError:
        pass
finally:
    if cc is not None and cc.poll() is None:
        try:
            os.killpg(cc.pid, signal.SIGKILL)
        except OSError:
            pass
        cc.wait()
    shutil.rmtree(work, ignore_errors=True)
"""


def build_time_s() -> float:
    """Seconds this process has waited for C generation and compilation (cache misses).

    All of a build it waited for (:func:`compiled` without ``background``,
    :func:`wait_builds`), only the start of one that ran in the background.
    """
    return _build_s


def cache_dir() -> Path:
    """Directory of compiled artifacts."""
    root = os.environ.get("PARASWARM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "paraswarm")
    return Path(root)


def _compiler() -> str | None:
    cc = os.environ.get("CC") or "cc"
    return shutil.which(cc) or shutil.which("gcc")


def _disabled() -> bool:
    return os.environ.get("PARASWARM_NO_CODEGEN", "") in ("1", "true", "yes")


def _wait_always() -> bool:
    return os.environ.get("PARASWARM_CODEGEN_WAIT", "") in ("1", "true", "yes")


def codegen_enabled() -> bool:
    """True when C code generation will be attempted."""
    return not _disabled() and _compiler() is not None


def _fallback(fun: ca.Function, why: str) -> ca.Function:
    global _warned
    if not _warned:
        warnings.warn(f"paraswarm: using interpreted CasADi functions ({why}); results are identical, only slower")
        _warned = True
    return fun


class _Build:
    """One artifact's build: started here, or by another process holding its lock."""

    def __init__(self, name: str, target: Path, text: str, cc: str):
        self.name, self.target, self.text, self.cc = name, target, text, cc
        self.lock = target.with_name(target.name + ".lock")
        self.proc: subprocess.Popen | None = None
        self.pid = os.getpid()  # the process that owns ``proc``
        self.started = False  # whether this process has started a build of it
        self.result: ca.Function | None = None
        self.error: str | None = None
        self._next = 0.0

    @property
    def finished(self) -> bool:
        return self.result is not None or self.error is not None

    def _take_lock(self):
        """The lock's descriptor, held, or ``None`` when another process holds it."""
        fd = os.open(self.lock, os.O_RDWR | os.O_CREAT, 0o644)
        if fcntl is None:
            return fd
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        return fd

    def _spawn(self, fd: int, nice: int) -> None:
        for old in self.target.parent.glob(".build-*"):  # left by a build process killed outright
            try:
                if time.time() - old.stat().st_mtime > 86400:
                    shutil.rmtree(old, ignore_errors=True)
            except OSError:
                pass
        work = None
        try:
            work = tempfile.mkdtemp(prefix=f".build-{self.target.stem}-", dir=self.target.parent)
            Path(work, "function.casadi").write_text(self.text, encoding="utf-8")
            env = dict(os.environ, PARASWARM_BUILD_NICE=str(nice))
            self.proc = subprocess.Popen(
                [sys.executable, "-c", _BUILDER, work, self.name, str(self.target), str(self.lock), self.cc, *_CFLAGS],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                pass_fds=(fd,))
        except BaseException:
            if work is not None:
                shutil.rmtree(work, ignore_errors=True)
            raise
        finally:
            os.close(fd)  # the build process holds the lock from here
        self.pid = os.getpid()

    def _try_start(self, nice: int | None = None) -> None:
        """Build it here (``nice``: the build process's niceness increment) unless it is
        published or being built elsewhere."""
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            fd = self._take_lock()
            if fd is None:
                return
            if self.target.exists():  # published by the holder just released
                os.close(fd)
                self._load()
                return
            self.started = True
            self._spawn(fd, _NICE if nice is None else nice)
        except OSError as exc:
            self._fail(f"compilation failed: {exc}")

    def _load(self) -> None:
        try:
            self.result = ca.external(self.name, str(self.target))
        except RuntimeError as exc:
            self._fail(f"loading {self.target} failed: {exc}")

    def _fail(self, why: str) -> None:
        self.error = why
        _fallback(None, why)

    def poll(self) -> None:
        """Look at the build once (reaps the build process when it has ended)."""
        if self.finished:
            return
        if self.proc is not None and self.pid == os.getpid():
            rc = self.proc.poll()
            if rc is None:
                return
            err = self.proc.stderr.read().decode(errors="replace").strip()
            self.proc.stderr.close()
            self.proc = None
            if rc == 0 and self.target.exists():
                self._load()
            else:
                self._fail(f"compilation failed: {err[:300] or f'build process exited with {rc}'}")
            return
        self.proc = None  # not ours (a process forked from the one that started it)
        if self.target.exists():
            self._load()
            return
        try:
            fd = self._take_lock()
        except OSError as exc:  # the cache directory is gone
            self._fail(f"compilation failed: {exc}")
            return
        if fd is None:
            return  # another process is building it
        os.close(fd)
        if self.target.exists():
            self._load()
        elif not self.started:
            self._try_start()
        else:
            self._fail("compilation failed: the build process ended without its artifact")

    def check(self) -> ca.Function | None:
        """The compiled function once published (looked for at most every ``_POLL_S``)."""
        if not self.finished:
            now = time.monotonic()
            if now < self._next:
                return None
            self._next = now + _POLL_S
            self.poll()
        return self.result

    def wait(self, deadline: float | None = None) -> bool:
        """Wait for the build to finish, until ``deadline`` (``time.monotonic()``)."""
        delay = 0.02
        while not self.finished:
            if self.proc is not None and self.pid == os.getpid():
                try:
                    self.proc.wait(None if deadline is None else max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            else:
                time.sleep(delay if deadline is None else max(0.0, min(delay, deadline - time.monotonic())))
                delay = min(2 * delay, 0.5)
            self.poll()
            if deadline is not None and time.monotonic() >= deadline:
                break
        return self.finished


class _Standin(ca.Function):
    """``fun`` (interpreted) while its build runs, the compiled function once the build
    has published it: a call, or an :class:`Evaluator` of it, checks.

    Sparsities and buffers are ``fun``'s; ``map`` gives a stand-in of the map that
    switches to the map of the compiled function. Pickles as the function in use.
    """

    def __init__(self, fun: ca.Function, build: _Build, derive=None):
        ca.Function.__init__(self, fun)
        self._build = build
        self._derive = derive
        self._done = None

    def compiled_now(self) -> ca.Function | None:
        """The compiled function this stands for, once its build has published it."""
        if self._done is None:
            done = self._build.check()
            if done is not None:
                self._done = done if self._derive is None else self._derive(done)
        return self._done

    def __call__(self, *args, **kwargs):
        done = self.compiled_now()
        return ca.Function.__call__(self, *args, **kwargs) if done is None else done(*args, **kwargs)

    def map(self, *args):
        derive = self._derive
        return _Standin(ca.Function.map(self, *args), self._build,
                        lambda f: (f if derive is None else derive(f)).map(*args))

    def __reduce__(self):
        done = self.compiled_now()
        return _plain, (ca.Function(self if done is None else done),)


def _plain(fun: ca.Function) -> ca.Function:
    return fun


def compiled(fun: ca.Function, *, background: bool = False) -> ca.Function:
    """A compiled equivalent of ``fun`` (same name, inputs and outputs), or ``fun``.

    Parameters
    ----------
    fun : casadi.Function
        Function to compile; its name is used for the C symbol.
    background : bool
        On a cache miss, return at once: the build runs in its own process while the
        caller goes on, and the result is a stand-in that evaluates ``fun`` interpreted
        until the compiled code is published, then (through an :class:`Evaluator`, also
        of its ``map``) the compiled code. Without it, or with
        ``PARASWARM_CODEGEN_WAIT=1``, wait for the build.

    Returns
    -------
    casadi.Function
        The loaded artifact (a cache hit, or a build waited for); a stand-in (a
        background build); ``fun`` itself when C cannot be generated or built (with a
        warning, once per process).
    """
    global _build_s
    if _disabled():
        return _fallback(fun, "PARASWARM_NO_CODEGEN is set")
    cc = _compiler()
    if cc is None:
        return _fallback(fun, "no C compiler found")
    background = background and not _wait_always()
    name = fun.name()
    text = fun.serialize()
    key = hashlib.sha256((text + ca.__version__ + " ".join(_CFLAGS)).encode()).hexdigest()[:16]
    target = cache_dir() / f"{name}_{key}.so"
    build = _builds.get(str(target))
    if build is None and target.exists():
        try:
            return ca.external(name, str(target))
        except RuntimeError as exc:
            return _fallback(fun, f"loading {target} failed: {exc}")
    if build is None or not (build.finished or background):
        t0 = time.perf_counter()
        try:
            if build is None:
                build = _builds[str(target)] = _Build(name, target, text, cc)
                build._try_start(_NICE if background else 0)
            if not background:
                build.wait()
        finally:
            _build_s += time.perf_counter() - t0
    build.check()
    if build.result is not None:
        return build.result
    if build.error is not None:
        return fun
    return _Standin(fun, build)


def pending_builds() -> int:
    """How many of the builds this process started or is waiting on have not finished."""
    for b in _builds.values():
        b.poll()
    return sum(not b.finished for b in _builds.values())


def wait_builds(timeout: float | None = None) -> bool:
    """Wait for the builds this process started or is waiting on (background ones).

    Parameters
    ----------
    timeout : float, optional
        At most this many seconds in all.

    Returns
    -------
    bool
        True when every build has finished (published, or failed with its warning).
    """
    global _build_s
    t0 = time.perf_counter()
    deadline = None if timeout is None else time.monotonic() + timeout
    try:
        done = [b.wait(deadline) for b in list(_builds.values())]  # every one, not up to a first unfinished
        return all(done)
    finally:
        _build_s += time.perf_counter() - t0


class Evaluator:
    """Call a ``casadi.Function`` with NumPy arrays, and get NumPy arrays back, through
    its buffer interface (``Function.buffer``): no ``DM`` conversion on either side.

    The same generated (or interpreted) code runs as with ``fun(*args)``, so the results
    are identical; the marshalling is what it saves (0.25 ms of a 0.6 ms call of the
    NMPC's horizon, whose sparse Jacobian output a ``DM`` densifies slowly). Inputs are
    dense, of the input's shape (a matrix is read column by column, as CasADi stores
    it; a vector may be 1-D or a row; a scalar fills the whole input); outputs are fresh
    dense arrays of the function's output shapes (sparse outputs scattered into zeros).
    The buffers are reused by every call: not thread-safe or re-entrant, but callers
    that take turns may share one (copies of an NMPC tracker do). Pickles as its
    function (the buffers are rebuilt). Of a stand-in for a function being compiled
    (``compiled(..., background=True)``, or its ``map``), it evaluates the interpreted
    function until the compiled one is published, then the compiled one (checked at
    the start of a call, at most every 0.25 s).

    Parameters
    ----------
    fun : casadi.Function
        The function to evaluate; its inputs must be dense.
    """

    def __init__(self, fun: ca.Function):
        self._standin = fun if isinstance(fun, _Standin) else None
        self._bind(fun)

    def _bind(self, fun: ca.Function) -> None:
        self.fun = fun
        for i in range(fun.n_in()):
            if not fun.sparsity_in(i).is_dense():
                raise ValueError(f"Evaluator({fun.name()}): input {fun.name_in(i)} is sparse; only dense inputs")
        self._buf, self._eval = fun.buffer()
        self._args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self._res = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))
        self._in_shapes = [fun.size_in(i) for i in range(fun.n_in())]
        self._shapes = [fun.size_out(i) for i in range(fun.n_out())]
        self._scatter = []
        for i in range(fun.n_out()):
            sp = fun.sparsity_out(i)
            self._scatter.append(None if sp.is_dense() else tuple(np.array(v, dtype=int) for v in sp.get_triplet()))

    def __reduce__(self):
        return (Evaluator, (self.fun if self._standin is None else self._standin,))

    def _set(self, i: int, x) -> None:
        a, shape = self._args[i], self._in_shapes[i]
        x = np.asarray(x, dtype=float)
        if x.size == 1:
            a[:] = float(x.reshape(-1)[0])
        elif x.size == a.size and (x.ndim < 2 or x.shape == shape or (min(shape) == 1 and min(x.shape) == 1)):
            a[:] = x.ravel(order="F")
        else:
            raise ValueError(f"{self.fun.name()}: input {self.fun.name_in(i)} expects shape {shape}, "
                             f"got {x.shape}")

    def __call__(self, *args):
        """Outputs of ``fun(*args)`` as ndarrays (a tuple when there are several)."""
        if len(args) != len(self._args):
            raise TypeError(f"{self.fun.name()} takes {len(self._args)} inputs, got {len(args)}")
        if self._standin is not None:
            done = self._standin.compiled_now()
            if done is not None:
                self._standin = None
                self._bind(done)
        for i, x in enumerate(args):
            self._set(i, x)
        self._eval()
        if self._buf.ret() != 0:
            raise RuntimeError(f"{self.fun.name()}: evaluation failed (return code {self._buf.ret()})")
        outs = []
        for r, shape, sc in zip(self._res, self._shapes, self._scatter):
            if sc is None:
                outs.append(r.reshape(shape, order="F").copy())
            else:
                o = np.zeros(shape)
                o[sc[0], sc[1]] = r
                outs.append(o)
        return outs[0] if len(outs) == 1 else tuple(outs)
