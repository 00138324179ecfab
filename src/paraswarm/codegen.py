"""Compile CasADi functions to C shared objects, cached on disk, with a fallback.

The interpreted CasADi virtual machine is convenient but about an order of magnitude
slower than generated C. :func:`compiled` generates C for a function, builds it with
the system C compiler and loads it back as a ``casadi.external``; the artifact is cached
under ``$PARASWARM_CACHE`` (default ``~/.cache/paraswarm``) keyed by a hash of the
function's serialised expression graph (deterministic, and about three times cheaper
than generating its C source), the CasADi version and the compiler flags, so it is
built once per machine, not on every run, and the C source is generated only then.
Without a working compiler, or with ``PARASWARM_NO_CODEGEN=1``, the interpreted
function is returned unchanged (same results, slower) and a single warning says so.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["compiled", "cache_dir", "codegen_enabled", "build_time_s", "Evaluator"]

_CFLAGS = ["-O2", "-shared", "-fPIC"]
_warned = False
_build_s = 0.0  # C generation and compilation in this process, s


def build_time_s() -> float:
    """Seconds this process has spent generating and compiling C (cache misses only)."""
    return _build_s


def cache_dir() -> Path:
    """Directory of compiled artifacts."""
    root = os.environ.get("PARASWARM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "paraswarm")
    return Path(root)


def _compiler() -> str | None:
    cc = os.environ.get("CC") or "cc"
    return shutil.which(cc) or shutil.which("gcc")


def codegen_enabled() -> bool:
    """True when C code generation will be attempted."""
    return os.environ.get("PARASWARM_NO_CODEGEN", "") not in ("1", "true", "yes") and _compiler() is not None


def _fallback(fun: ca.Function, why: str) -> ca.Function:
    global _warned
    if not _warned:
        warnings.warn(f"paraswarm: using interpreted CasADi functions ({why}); results are identical, only slower")
        _warned = True
    return fun


def compiled(fun: ca.Function) -> ca.Function:
    """A compiled equivalent of ``fun`` (same name, inputs and outputs), or ``fun``.

    Parameters
    ----------
    fun : casadi.Function
        Function to compile; its name is used for the C symbol.
    """
    global _build_s
    if os.environ.get("PARASWARM_NO_CODEGEN", "") in ("1", "true", "yes"):
        return _fallback(fun, "PARASWARM_NO_CODEGEN is set")
    cc = _compiler()
    if cc is None:
        return _fallback(fun, "no C compiler found")
    name = fun.name()
    key = hashlib.sha256((fun.serialize() + ca.__version__ + " ".join(_CFLAGS)).encode()).hexdigest()[:16]
    target = cache_dir() / f"{name}_{key}.so"
    if not target.exists():
        t0 = time.perf_counter()
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory() as tmp:
                cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
                cg.add(fun)
                cg.generate(tmp + os.sep)
                c_file = Path(tmp, f"{name}.c")
                so_tmp = Path(tmp, f"{name}.so")
                subprocess.run([cc, *_CFLAGS, str(c_file), "-o", str(so_tmp), "-lm"], check=True,
                               capture_output=True, timeout=600)
                # Atomic publish: concurrent processes never load a half-written file.
                fd, part = tempfile.mkstemp(dir=target.parent, suffix=".so.part")
                os.close(fd)
                shutil.copyfile(so_tmp, part)
                os.replace(part, target)
        except (OSError, subprocess.SubprocessError) as exc:
            detail = getattr(exc, "stderr", b"") or b""
            return _fallback(fun, f"compilation failed: {exc} {detail.decode(errors='replace')[:200]}")
        finally:
            _build_s += time.perf_counter() - t0
    try:
        return ca.external(name, str(target))
    except RuntimeError as exc:
        return _fallback(fun, f"loading {target} failed: {exc}")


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
    function (the buffers are rebuilt).

    Parameters
    ----------
    fun : casadi.Function
        The function to evaluate; its inputs must be dense.
    """

    def __init__(self, fun: ca.Function):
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
        return (Evaluator, (self.fun,))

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
