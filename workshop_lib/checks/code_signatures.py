"""What the student's own code shows, whatever the exercise: constructs that no exercise
needs, read from the function's source, named first when a result is wrong.

A wrong value can fit several mistakes: ``0.04 // (0.5 + 1.5*a)`` makes τ come out as 0,
which reads like a wrong time constant. When the source holds a construct that no
equation of the handout uses, that construct is the likelier cause, so it is named
before any parameter is blamed. Only the function's own source is read (``inspect``, as
the student saved it); nothing is run. A function whose source cannot be read (compiled
from bytes), and anything that is not a Python function (the grader's stand-in for a
sandboxed submission), is not read.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
from pathlib import Path
from typing import Callable

from ..model.student_code import unprotected
from .outcome import Finding

#: NumPy's array makers that copy the dtype of their first argument.
_LIKE_MAKERS = ("zeros_like", "ones_like", "empty_like", "full_like")
#: dtype= values that hold whole numbers or truth values only.
_WHOLE_DTYPES = ("int", "bool", "int8", "int16", "int32", "int64", "uint8", "bool_")


def _source_tree(function: Callable | None) -> tuple[ast.AST, list[str], int, str] | None:
    """(the function's syntax tree, its source lines, its first line number in the file,
    the file's name), or None when its source cannot be read."""
    student = unprotected(function) if function is not None else None
    # A Python function only: the grader's stand-in for a sandboxed submission carries a
    # __code__ too, and the grader never reads or parses a submission's bytes itself.
    if not inspect.isfunction(student):
        return None
    code = student.__code__
    try:
        lines, first = inspect.getsourcelines(student)
        tree = ast.parse(textwrap.dedent("".join(lines)))
    except (OSError, TypeError, SyntaxError, ValueError):
        return None
    return tree, lines, first, Path(code.co_filename).name


def _called_name(node: ast.Call) -> str:
    """'zeros_like' for np.zeros_like(...) or zeros_like(...); '' for anything else."""
    target = node.func
    if isinstance(target, ast.Attribute):
        return target.attr
    return target.id if isinstance(target, ast.Name) else ""


def _dtype_keyword(node: ast.Call) -> str | None:
    """The name given as dtype= (``int`` for dtype=int or dtype=np.int64's 'int64')."""
    for keyword in node.keywords:
        if keyword.arg == "dtype":
            value = keyword.value
            if isinstance(value, ast.Attribute):
                return value.attr
            if isinstance(value, ast.Name):
                return value.id
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                return value.value
            return ""
    return None


def _floor_division(node: ast.AST) -> bool:
    return (isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.FloorDiv)
            ) or (isinstance(node, ast.Call) and _called_name(node) == "floor_divide")


def _array_from_comparison(node: ast.AST) -> bool:
    """np.zeros_like(emg > a) and its kind: an array that copies a comparison's bool dtype."""
    return (isinstance(node, ast.Call) and _called_name(node) in _LIKE_MAKERS and
            bool(node.args) and isinstance(node.args[0], ast.Compare)
            and _dtype_keyword(node) is None)


def _whole_number_array(node: ast.AST) -> bool:
    return isinstance(node, ast.Call) and _dtype_keyword(node) in _WHOLE_DTYPES


#: (what a node is, message, hint) of each construct no exercise needs, most telling first.
_CONSTRUCTS: tuple[tuple[Callable[[ast.AST], bool], str, str], ...] = (
    (_floor_division,
     "uses `//`, floor division, which keeps only the whole part of a quotient "
     "(0.04 // 0.8 is 0.0, 3.7 // 1 is 3.0)",
     "use `/` to divide: every quotient in the model has decimals"),
    (_array_from_comparison,
     "makes an array from a comparison, so its dtype is bool: every number stored in it "
     "becomes True (1) or False (0)",
     "choose values per element with np.where(condition, value_if_true, value_if_false), "
     "or make the array from a float one: np.zeros_like(emg, dtype=float)"),
    (_whole_number_array,
     "makes an array of whole numbers or truth values (dtype=int or bool): every number "
     "stored in it loses its decimals",
     "make the array with dtype=float (or compute the values directly, without an array "
     "to fill)"),
)


def code_findings(function: Callable | None) -> list[Finding]:
    """Each construct of :data:`_CONSTRUCTS` in ``function``'s source, with the line it is
    on, most telling first; [] when there is none or the source cannot be read."""
    found = _source_tree(function)
    if found is None:
        return []
    tree, lines, first, filename = found
    findings = []
    for matches, message, hint in _CONSTRUCTS:
        node = next((node for node in ast.walk(tree) if matches(node)), None)
        if node is None:
            continue
        number = first + getattr(node, "lineno", 1) - 1
        text = lines[getattr(node, "lineno", 1) - 1].strip()
        findings.append(Finding(f"{message} (line {number} of {filename}: `{text}`)", hint))
    return findings
