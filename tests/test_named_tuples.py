"""Kernels that take named tuples (a WallGrid, a CellList, the rules): the rule that keeps them right.

numba's parallel loops lose the writes made to an array inside a tuple
argument (numba issues 5872, 7135 and 10338, open in 0.68: the first test
shows it on a toy kernel, so a numba that fixes it is noticed), and an
array taken out of a tuple inside a parallel loop costs a reference count
per access. So a kernel reads its tuples' fields by attribute before its
loops (``engine.city.walls.WallGrid``), and every array a parallel kernel
writes is a plain argument. The second test holds every numba function of
the engine and its systems to that.
"""

from __future__ import annotations

import ast
from collections import namedtuple
from pathlib import Path

import numba as nb
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
Pair = namedtuple("Pair", "a b")


@nb.njit(parallel=True)
def _write_inside_the_tuple(out):
    for r in nb.prange(out.a.shape[0]):
        out.a[r] = 5


@nb.njit(parallel=True)
def _write_a_plain_argument(a, out):
    for r in nb.prange(a.shape[0]):
        a[r] = out.b[r] + 5


def test_parallel_writes_land_in_plain_arguments_not_in_tuples():
    pair = Pair(np.zeros(3, np.int32), np.full(3, 2, np.int32))
    plain = np.zeros(3, np.int32)
    _write_a_plain_argument(plain, pair)
    assert plain.tolist() == [7, 7, 7], "a tuple's arrays read well"
    _write_inside_the_tuple(pair)
    assert pair.a.tolist() == [0, 0, 0], "numba keeps writes into a tuple's arrays now: the rule may be relaxed"


def _numba_functions(tree: ast.Module):
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            decorators = [ast.unparse(d) for d in node.decorator_list]
            if any("njit" in d for d in decorators):
                yield node, any("parallel=True" in d for d in decorators)


def _base(target):
    while isinstance(target, ast.Subscript):
        target = target.value
    return target


def breaches(function: ast.FunctionDef, parallel: bool) -> list[str]:
    """``a, b = arg`` of an argument anywhere; in a parallel function, a write into an array taken from an
    argument's field (``arg.x[i] = ...``, or ``x = arg.x`` then ``x[i] = ...``)."""
    arguments = {a.arg for a in function.args.args}
    fields, found = set(), []
    for node in ast.walk(function):
        if isinstance(node, ast.Assign):
            target, value = node.targets[0], node.value
            if isinstance(target, ast.Tuple) and isinstance(value, ast.Name) and value.id in arguments:
                found.append(ast.unparse(node))
            pairs = zip(target.elts, value.elts) if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) \
                else [(target, value)]
            for name, source in pairs:
                if (isinstance(name, ast.Name) and isinstance(source, ast.Attribute)
                        and isinstance(source.value, ast.Name) and source.value.id in arguments):
                    fields.add(name.id)
    if parallel:
        for node in ast.walk(function):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] \
                if isinstance(node, ast.AugAssign) else []
            for target in targets:
                for one in (target.elts if isinstance(target, ast.Tuple) else [target]):
                    if not isinstance(one, ast.Subscript):
                        continue
                    base = _base(one)
                    if (isinstance(base, ast.Name) and base.id in fields) or (
                            isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name)
                            and base.value.id in arguments):
                        found.append(ast.unparse(node))
    return found


def test_the_rule_catches_both_breaches():
    source = ("@nb.njit(parallel=True)\ndef k(out, grid, plain):\n    a, b = grid\n    x = out.x\n"
              "    for r in nb.prange(3):\n        x[r] = 1\n        out.y[r] += 1\n        plain[r] = grid.z[r]\n")
    (function, parallel), = _numba_functions(ast.parse(source))
    assert breaches(function, parallel) == ["a, b = grid", "x[r] = 1", "out.y[r] += 1"]


def test_no_numba_function_writes_through_a_tuple_argument():
    found = []
    paths = sorted((ROOT / "engine").rglob("*.py")) + sorted((ROOT / "systems").rglob("*.py"))
    for path in paths:
        for function, parallel in _numba_functions(ast.parse(path.read_text(), str(path))):
            found += [f"{path.relative_to(ROOT)} {function.name}: {line}" for line in breaches(function, parallel)]
    assert len(paths) > 50 and not found, found
