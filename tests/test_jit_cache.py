"""The compiled-kernel cache is keyed by the sources, so a kernel never runs code compiled from an older version of
a file it inlines (numba's own cache checks only the kernel's own file)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numba

from engine.jit_cache import COMPILE_SETTINGS, OWN_MARK, cache_key, prune, sources_key, use_keyed_cache

ROOT = Path(__file__).resolve().parent.parent


def write_package(root: Path, value: int) -> None:
    """A helper inlined into a kernel of another file, returning ``value``."""
    root.mkdir(exist_ok=True)
    (root / "helper.py").write_text(textwrap.dedent(f"""
        import numba as nb

        @nb.njit(cache=True, inline="always")
        def value():
            return {value}
        """))
    kernel = root / "kernel.py"
    if not kernel.exists():  # written once: its own time stamp and size never change
        kernel.write_text(textwrap.dedent("""
            import numba as nb
            from helper import value

            @nb.njit(cache=True)
            def answer():
                return value() * 10
            """))


def fresh_env(**extra: str) -> dict:
    """This process's environment without the numba cache folder importing the engine set (a child keys its
    own), plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", OWN_MARK)}
    return {**env, **extra}


def run_kernel(package: Path, cache: Path) -> str:
    """The kernel's answer in a fresh interpreter that keys the cache by ``package``."""
    script = textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(ROOT)!r}, {str(package)!r}]
        from engine.jit_cache import use_keyed_cache
        use_keyed_cache(roots=[{str(package)!r}], folder={str(cache)!r})
        import kernel
        print(kernel.answer())
        """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=fresh_env(),
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_kernel_sees_a_change_in_a_file_it_inlines(tmp_path):
    package, cache = tmp_path / "package", tmp_path / "cache"
    write_package(package, 1)
    assert run_kernel(package, cache) == "10"
    assert list(cache.rglob("*.nbi")), "the kernel was cached"
    assert run_kernel(package, cache) == "10"  # unchanged: loaded
    write_package(package, 2)  # only the inlined helper's file changes
    assert run_kernel(package, cache) == "20"


def test_the_key_follows_every_byte_and_name_of_the_sources(tmp_path):
    a, b = tmp_path / "a" / "pkg", tmp_path / "b" / "pkg"
    for root in (a, b):
        (root / "sub").mkdir(parents=True)
        (root / "one.py").write_text("x = 1\n")
        (root / "sub" / "two.py").write_text("y = 2\n")
        (root / "notes.txt").write_text("not a source")
    assert sources_key([a]) == sources_key([b])  # the same tree anywhere
    (b / "notes.txt").write_text("still not a source")
    assert sources_key([a]) == sources_key([b])
    (b / "sub" / "two.py").write_text("y = 3\n")
    assert sources_key([a]) != sources_key([b])
    (b / "sub" / "two.py").write_text("y = 2\n")
    (b / "sub" / "two.py").rename(b / "sub" / "three.py")
    assert sources_key([a]) != sources_key([b])


def test_numbas_settings_that_change_the_code_key_it_apart(tmp_path):
    """Code compiled with debug information (a profiling run) is not the code a later plain run loads."""
    (tmp_path / "one.py").write_text("x = 1\n")
    plain = cache_key([tmp_path], environ={})
    assert plain == sources_key([tmp_path])  # nothing set: the sources alone, as before
    assert cache_key([tmp_path], environ={"PATH": "/bin", "NUMBA_NUM_THREADS": "1"}) == plain  # not code settings
    keys = {cache_key([tmp_path], environ={name: "1"}) for name in COMPILE_SETTINGS}
    assert len(keys) == len(COMPILE_SETTINGS) and plain not in keys
    assert cache_key([tmp_path], environ={"NUMBA_OPT": "0"}) != cache_key([tmp_path], environ={"NUMBA_OPT": "3"})


def test_a_debug_run_caches_its_kernels_in_a_folder_of_its_own(tmp_path):
    script = f"import sys; sys.path.insert(0, {str(ROOT)!r}); import engine, numba; print(numba.config.CACHE_DIR)"
    folders = []
    for extra in ({}, {"NUMBA_DEBUGINFO": "1"}):
        env = {k: v for k, v in fresh_env(THRONG_CACHE_DIR=str(tmp_path)).items() if k not in COMPILE_SETTINGS}
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env={**env, **extra},
                              timeout=300)
        assert done.returncode == 0, done.stderr
        folders.append(Path(done.stdout.strip()))
    assert folders[0] != folders[1] and folders[0].parent == folders[1].parent == tmp_path / "numba"


def test_pruning_keeps_the_most_recently_used_folders(tmp_path):
    now = time.time()
    for k in range(7):
        folder = tmp_path / f"key{k}"
        folder.mkdir()
        (folder / "kernel.nbi").write_bytes(b"x")
        os.utime(folder, (now - 100 * k, now - 100 * k))  # key0 newest
    prune(tmp_path, keep=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["key0", "key1", "key2"]


def test_importing_the_engine_keys_the_cache_under_the_cache_folder(tmp_path):
    env = fresh_env(THRONG_CACHE_DIR=str(tmp_path))
    script = f"import sys; sys.path.insert(0, {str(ROOT)!r}); import engine, numba; print(numba.config.CACHE_DIR)"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert Path(done.stdout.strip()) == tmp_path / "numba" / cache_key(environ=env)[:16]


def test_a_users_own_numba_cache_folder_is_left_alone(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.delenv(OWN_MARK, raising=False)
    before = numba.config.CACHE_DIR
    assert use_keyed_cache(folder=tmp_path / "ours") is None
    assert numba.config.CACHE_DIR == before
    assert not (tmp_path / "ours").exists()


def test_an_unwritable_cache_folder_leaves_numba_as_it_was(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.delenv(OWN_MARK, raising=False)
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where the cache folder would go")
    before = numba.config.CACHE_DIR
    assert use_keyed_cache(folder=blocker) is None
    assert numba.config.CACHE_DIR == before and "NUMBA_CACHE_DIR" not in os.environ
