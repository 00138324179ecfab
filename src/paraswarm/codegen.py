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
import warnings
from pathlib import Path

import casadi as ca

__all__ = ["compiled", "cache_dir", "codegen_enabled"]

_CFLAGS = ["-O2", "-shared", "-fPIC"]
_warned = False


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
    if os.environ.get("PARASWARM_NO_CODEGEN", "") in ("1", "true", "yes"):
        return _fallback(fun, "PARASWARM_NO_CODEGEN is set")
    cc = _compiler()
    if cc is None:
        return _fallback(fun, "no C compiler found")
    name = fun.name()
    key = hashlib.sha256((fun.serialize() + ca.__version__ + " ".join(_CFLAGS)).encode()).hexdigest()[:16]
    target = cache_dir() / f"{name}_{key}.so"
    if not target.exists():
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
    try:
        return ca.external(name, str(target))
    except RuntimeError as exc:
        return _fallback(fun, f"loading {target} failed: {exc}")
