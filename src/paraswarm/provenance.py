"""What program made a result: the installed package's source, its git commit and the
versions of the libraries a flight's numbers depend on.

A campaign's run id hashes :func:`source_hash` (so a run flown by other code is another
run), and every stored run row and the campaign's manifest carry :func:`provenance`.
Beyond the paper.
"""

from __future__ import annotations

import functools
import hashlib
import platform
import subprocess
from pathlib import Path

__all__ = ["PACKAGE_DIR", "git_state", "library_versions", "provenance", "source_hash"]

#: The installed package's directory (``src/paraswarm`` in an editable install).
PACKAGE_DIR = Path(__file__).resolve().parent

#: File suffixes of the package that make its behaviour: its code and its data.
_SOURCE_SUFFIXES = (".py", ".csv", ".toml", ".json", ".c", ".h")


def _source_files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*")
                  if p.is_file() and p.suffix in _SOURCE_SUFFIXES and "__pycache__" not in p.parts)


def source_hash(root: "str | Path | None" = None) -> str:
    """SHA-256 (first 16 hex digits) over every source and data file of the package under
    ``root`` (default: the installed package), each with its path relative to ``root``:
    equal hashes are the same program, any edit of a file gives another.

    Parameters
    ----------
    root : path, optional
        A package directory, hashed as it is now; default :data:`PACKAGE_DIR`, hashed
        once per process (the program this process has loaded).
    """
    return _installed_hash() if root is None else _hash(Path(root))


@functools.lru_cache(maxsize=1)
def _installed_hash() -> str:
    return _hash(PACKAGE_DIR)


def _hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in _source_files(root):
        rel = p.relative_to(root).as_posix().encode()
        data = p.read_bytes()
        h.update(len(rel).to_bytes(4, "little") + rel + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:16]


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_state(root: "str | Path | None" = None) -> tuple[str, bool | None]:
    """``(commit, dirty)`` of the git checkout the package under ``root`` is installed
    from: the commit checked out, and whether the package's own files differ from it
    (uncommitted or untracked changes under ``root``). ``("", None)`` where the package
    is not in a git checkout (a wheel install). The installed package's is read once per
    process."""
    return _installed_git() if root is None else _git_state(Path(root))


@functools.lru_cache(maxsize=1)
def _installed_git() -> tuple[str, bool | None]:
    return _git_state(PACKAGE_DIR)


def _git_state(root: Path) -> tuple[str, bool | None]:
    commit = _git(["rev-parse", "HEAD"], root)
    if not commit:
        return "", None
    status = _git(["status", "--porcelain", "--", "."], root)
    return commit, bool(status) if status is not None else None


def library_versions() -> dict[str, str]:
    """The versions of Python and of the libraries the flights' numbers depend on."""
    import casadi
    import numpy

    from . import __version__

    out = {"paraswarm": __version__, "python": platform.python_version(), "casadi": casadi.__version__,
           "numpy": numpy.__version__}
    try:
        import ray

        out["ray"] = ray.__version__
    except ImportError:  # pragma: no cover - ray is a dependency
        out["ray"] = ""
    return out


def provenance() -> dict:
    """The program that runs here: ``code_hash`` (:func:`source_hash`), ``git_commit``,
    ``git_dirty`` and :func:`library_versions` (``*_version`` keys), as flat plain data."""
    commit, dirty = git_state()
    out = {"code_hash": source_hash(), "git_commit": commit, "git_dirty": dirty}
    out.update({f"{k}_version": v for k, v in library_versions().items()})
    return out
