"""A module of this repository as it was at another commit, for A/B timings of kernels in one process.

Only the one file is taken from the commit; its imports resolve in this
tree. The file is written once to a cache directory under the system's
temporary directory, keyed by its git blob, so numba's cache (stamped by
the file's time and size) stays valid between runs; when the file is the
same as this tree's, this tree's module is returned (a check of a
harness: the same outputs, a ratio of about 1).
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path
from collections.abc import Iterator
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def git(problem: str, *args: str) -> str:
    """``git ARGS`` in the repository; exits naming ``problem`` when it fails."""
    done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30)
    if done.returncode != 0:
        raise SystemExit(f"{problem} ({done.stderr.strip() or 'git ' + ' '.join(args) + ' failed'})")
    return done.stdout


@contextlib.contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """A temporary git worktree of commit ``rev`` (its path), removed afterwards, whatever happens inside; an
    unknown commit exits naming it before anything is checked out."""
    commit = git(f"no commit {rev!r}", "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}").strip()
    with tempfile.TemporaryDirectory() as scratch:
        tree = Path(scratch) / "rev"
        git(f"cannot check out {rev!r}", "worktree", "add", "--detach", "-q", str(tree), commit)
        try:
            yield tree
        finally:
            git("cannot remove the worktree", "worktree", "remove", "--force", str(tree))


def module_here(path: str) -> ModuleType:
    """This tree's module of ``path`` (relative to the repository)."""
    return importlib.import_module(path[:-len(".py")].replace("/", "."))


def module_at(rev: str, path: str) -> ModuleType:
    """The module of ``path`` (relative to the repository, e.g. ``systems/congestion.py``) at commit ``rev``."""
    blob = git(f"no {path} at {rev!r}", "rev-parse", "--verify", "--quiet", f"{rev}:{path}").strip()
    if blob == git(f"cannot hash {path}", "hash-object", path).strip():
        return module_here(path)
    where = Path(tempfile.gettempdir()) / "throng_at_rev" / blob
    copy = where / f"{Path(path).stem}_at_rev.py"
    if not copy.exists():
        where.mkdir(parents=True, exist_ok=True)
        part = copy.with_suffix(".py.part")
        part.write_text(git(f"cannot read {path} at {rev!r}", "show", f"{rev}:{path}"))
        part.replace(copy)
    spec = importlib.util.spec_from_file_location(f"at_rev_{blob[:12]}", copy)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # numba's cache unpickles by module name
    spec.loader.exec_module(module)
    return module
