"""Compiled kernels are cached in a folder per version of the engine's sources.

numba's own cache (``cache=True``) checks only each kernel's own file
(its time stamp and size). A kernel that inlines a function from another
file (``inline="always"``: every navigation kernel takes the wall tests of
``engine.city.walls`` that way) therefore keeps running the old code after
that other file changes, with no warning: a changed wall test would be
seen by the kernels of the changed file and not by the others. Importing
:mod:`engine` points numba's cache at ``cache_dir()/numba/<key>``, the key
a hash of every source file of the engine's packages (``engine/`` and
``systems/``, a few milliseconds to read), so any change to them compiles
afresh and an unchanged tree loads what it compiled before. numba's
settings that change the code it compiles (:data:`COMPILE_SETTINGS`:
debug information, the optimisation level, bounds checks) go into the
key too: numba's cache does not tell them apart, so a profiling run with
``NUMBA_DEBUGINFO=1`` (which keeps every variable alive to the end of its
scope: the steering ran 1.9x slower, ``docs/navigation_speed.md``) would
otherwise leave its code cached for every later run of that tree. The newest
``KEEP`` folders are kept, older ones removed. A ``NUMBA_CACHE_DIR`` set
by the user is left as it is (numba then caches by its own rule).
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

from engine.paths import cache_dir

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = (ROOT / "engine", ROOT / "systems")
OWN_MARK = "THRONG_NUMBA_CACHE_DIR"  # the NUMBA_CACHE_DIR this module set (a user's own is left alone)
KEEP = 4  # source versions whose kernels stay cached (a checkout and a few worktrees or recent edits)
COMPILE_SETTINGS = ("NUMBA_OPT", "NUMBA_DEBUGINFO", "NUMBA_EXTEND_VARIABLE_LIFETIMES", "NUMBA_BOUNDSCHECK",
                    "NUMBA_FASTMATH", "NUMBA_LOOP_VECTORIZE", "NUMBA_SLP_VECTORIZE")  # numba's, changing the code


def sources_key(roots=PACKAGES) -> str:
    """Hex digest over the relative path and the bytes of every ``.py`` file under ``roots``, in path order."""
    digest = hashlib.sha256()
    for root in roots:
        root = Path(root)
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{root.name}/{path.relative_to(root).as_posix()}\0".encode())
            digest.update(path.read_bytes())
            digest.update(b"\0")
    return digest.hexdigest()


def cache_key(roots=PACKAGES, environ=None) -> str:
    """:func:`sources_key` of ``roots`` with the :data:`COMPILE_SETTINGS` set in ``environ`` (default
    ``os.environ``), so code compiled under other settings is cached apart; unset ones add nothing."""
    environ = os.environ if environ is None else environ
    settings = "".join(f"{name}={environ[name]}\0" for name in COMPILE_SETTINGS if name in environ)
    key = sources_key(roots)
    return key if not settings else hashlib.sha256(f"{key}\0{settings}".encode()).hexdigest()


def prune(folder: Path, keep: int = KEEP) -> None:
    """Remove all but the ``keep`` most recently used subfolders of ``folder`` (by modification time)."""
    folders = sorted((p for p in folder.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in folders[keep:]:
        shutil.rmtree(old, ignore_errors=True)


def use_keyed_cache(roots=PACKAGES, folder: Path | None = None) -> Path | None:
    """Point numba's cache at ``folder`` (default ``cache_dir()/numba``) / the key of ``roots``, mark it used and
    prune the others; returns the folder, or None when the user set ``NUMBA_CACHE_DIR`` (left as it is) or the
    folder cannot be written. Must run before the kernels are defined (numba reads the folder when a kernel is
    decorated). The folder goes to the environment too (numba re-reads it when compiling; child processes
    inherit it, marked as ours in ``OWN_MARK``, so one running another tree keys its own)."""
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen and chosen != os.environ.get(OWN_MARK):
        return None
    try:
        base = Path(folder) if folder is not None else cache_dir() / "numba"
        keyed = base / cache_key(roots)[:16]
        keyed.mkdir(parents=True, exist_ok=True)
        os.utime(keyed)  # the most recently used, so pruning keeps it
        prune(base)
    except (OSError, RuntimeError):  # an unwritable cache, no home folder: numba keeps its own rule
        return None
    import numba

    os.environ["NUMBA_CACHE_DIR"] = os.environ[OWN_MARK] = str(keyed)
    numba.config.CACHE_DIR = str(keyed)
    return keyed
