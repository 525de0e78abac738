"""The student's file, generated from the one solution source (nbgrader's idea): the
``stubs`` command.

``solutions/exercises.py`` is the one source of ``workshop_lib/exercises.py``: the module's and
every function's docstring are the student's, and what the student must not see sits between
a ``### BEGIN SOLUTION`` line and a ``### END SOLUTION`` line (:data:`BEGIN`, :data:`END`).
The stubs are that file with each such region replaced:

- inside an exercise function (a name of :data:`~workshop_lib.model.exercise_spec.SPECS`), by
  the stub's ``raise NotImplementedError(...)``, whose message :func:`stub_message` makes from
  the spec (the same words ``not_implemented_message`` gives wherever a stub is called);
- at the top level (the solutions' own notes, constants and helpers), by nothing: the region
  goes with the blank lines before it.

What it trusts: nothing about the solution file's shape. It refuses, in one line naming the
file and the line, a marker without its partner, a region inside another, a region in a
function that is not an exercise's, an exercise function whose body is not its docstring and
one region (so no line of an answer can sit outside the markers), and a spec whose function is
missing. What it writes is checked again: every exercise function is its docstring and the
stub, and no marker is left.

``python -m workshop_lib stubs`` writes the stubs; ``--check`` only says whether the file is
what it would write (``tests/test_stubs.py`` and the release ask the same question through
:func:`stale_stubs`). The module lives in ``delivery/``, which the student release leaves
out, like ``solutions/``.
"""

from __future__ import annotations

import argparse
import ast
import os
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path

from ..errors import WorkshopError
from ..model.exercise_spec import SPEC, SPECS, ExerciseSpec
from ..model.student_code import STUDENT_FILE, not_implemented_message

PROJECT_ROOT = Path(__file__).resolve().parents[2]
#: The one solution source, and the student's file generated from it.
SOLUTION_FILE = PROJECT_ROOT / "solutions" / "exercises.py"
STUBS_FILE = PROJECT_ROOT / STUDENT_FILE
#: The lines that open and close a solution region (nbgrader's markers).
BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
MARKERS = (BEGIN, END)
#: Characters of the stub's message per line: with the indentation and the quotes each line
#: stays within ruff's 100 (the width the stubs were written to by hand).
MESSAGE_WIDTH = 86
#: The command that regenerates the stubs, as messages name it.
COMMAND = "python -m workshop_lib stubs"


class StubError(WorkshopError):
    """The solution source cannot be turned into stubs (one line: the file, the line, why)."""


@dataclass(frozen=True)
class Region:
    """One solution region: its marker lines (1-based) and the exercise function it is the
    body of (None at the top level)."""

    begin: int
    end: int
    function: str | None
    indent: str


def stub_message(spec: ExerciseSpec) -> str:
    """What the stub of ``spec`` raises: "Student exercise: NAME (WHERE) is not implemented
    yet: edit workshop_lib/exercises.py, function NAME"."""
    return f"Student exercise: {spec.name} ({spec.where}) is {not_implemented_message(spec.name)}"


def stub_lines(spec: ExerciseSpec, indent: str) -> list[str]:
    """The stub's ``raise NotImplementedError(...)``, its message wrapped at MESSAGE_WIDTH."""
    chunks = textwrap.wrap(stub_message(spec), width=MESSAGE_WIDTH, drop_whitespace=False)
    quoted = [f'{indent}    "{chunk}"' for chunk in chunks]
    return [f"{indent}raise NotImplementedError(", *quoted[:-1], quoted[-1] + ")"]


def _marker(line: str) -> str | None:
    text = line.strip()
    return text if text in MARKERS else None


def find_regions(source: str, where: str) -> list[Region]:
    """The solution regions of ``source`` (``where`` names it in messages), checked."""
    try:
        tree = ast.parse(source)
    except SyntaxError as error:
        raise StubError(f"{where}:{error.lineno}: a syntax error ({error.msg}): no stubs "
                        f"from a file that does not compile") from None
    _check_every_exercise_is_there(tree, where)
    lines = source.splitlines()
    regions, begin = [], None
    for number, line in enumerate(lines, 1):
        marker = _marker(line)
        if marker == BEGIN:
            if begin is not None:
                raise StubError(f"{where}:{number}: {BEGIN} inside the region opened on line "
                                f"{begin}: close it with {END} first")
            begin = number
        elif marker == END:
            if begin is None:
                raise StubError(f"{where}:{number}: {END} without a {BEGIN} before it")
            regions.append(_region(tree, begin, number, lines, where))
            begin = None
    if begin is not None:
        raise StubError(f"{where}:{begin}: {BEGIN} without its {END}")
    _check_every_exercise_has_its_region(tree, regions, lines, where)
    return regions


def _region(tree: ast.Module, begin: int, end: int, lines: list[str], where: str) -> Region:
    """The region between the marker lines ``begin`` and ``end``, and whose body it is.

    A region belongs to the function whose span holds its BEGIN line (a function's last
    statement ends before its END comment); it must close before the next top-level
    statement.
    """
    indent = _indent(lines[begin - 1])
    if _indent(lines[end - 1]) != indent:
        raise StubError(f"{where}:{end}: {END} is not indented as its {BEGIN} (line {begin})")
    functions = [node for node in ast.walk(tree)
                 if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))]
    inside = [node for node in functions if node.lineno < begin <= _last_line(node)]
    if not inside:
        return Region(begin, end, None, indent)
    function = max(inside, key=lambda node: node.lineno)       # the innermost
    later = [node.lineno for node in tree.body if node.lineno > _last_line(function)]
    if later and end > later[0]:
        raise StubError(f"{where}:{begin}: the region opened in {function.name} closes on "
                        f"line {end}, past the function's end: put its {END} before line "
                        f"{later[0]}")
    if function.name not in SPEC or function not in tree.body:
        raise StubError(f"{where}:{begin}: a solution region in {function.name}, which is not "
                        f"an exercise function: only an exercise's body becomes a stub (put "
                        f"a helper whole inside a top-level region)")
    return Region(begin, end, function.name, indent)


def _last_line(node: ast.stmt) -> int:
    """The node's last line (always set by ast.parse; typed Optional)."""
    return node.end_lineno or node.lineno


def _indent(line: str) -> str:
    return line[:len(line) - len(line.lstrip())]


def _check_every_exercise_is_there(tree: ast.Module, where: str) -> None:
    defined = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    for spec in SPECS:
        if spec.name not in defined:
            raise StubError(f"{where}: no function {spec.name}, which model/exercise_spec.py "
                            f"declares: write its solution there")


def _check_every_exercise_has_its_region(tree: ast.Module, regions: list[Region],
                                         lines: list[str], where: str) -> None:
    """Each spec's function's body is its docstring and one region (blank lines aside)."""
    defined = {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}
    for spec in SPECS:
        node = defined[spec.name]
        mine = [region for region in regions if region.function == spec.name]
        docstring_end = _last_line(node.body[0]) if ast.get_docstring(node) is not None \
            else node.body[0].lineno - 1
        if len(mine) != 1:
            raise StubError(f"{where}:{node.lineno}: {spec.name} has {len(mine)} solution "
                            f"regions, expected one: its body after the docstring between "
                            f"{BEGIN} and {END}")
        (region,) = mine
        if region.begin <= docstring_end:
            raise StubError(f"{where}:{region.begin}: {spec.name}'s docstring is inside its "
                            f"solution region: the docstring is the student's, open the "
                            f"region after it")
        outside = [number for number in range(docstring_end + 1, _last_line(node) + 1)
                   if not region.begin <= number <= region.end and lines[number - 1].strip()]
        if outside:
            raise StubError(f"{where}:{outside[0]}: a line of {spec.name} outside its solution "
                            f"region: the whole body after the docstring goes between "
                            f"{BEGIN} and {END}")


def generate_stubs(source: str, where: str = "solutions/exercises.py") -> str:
    """The student's exercises.py made from the solution source ``source``."""
    lines = source.splitlines()
    out: list[str] = []
    taken = 0
    for region in find_regions(source, where):
        out.extend(lines[taken:region.begin - 1])
        if region.function is None:
            while out and not out[-1].strip():     # the region goes with its blank lines
                out.pop()
        else:
            out.extend(stub_lines(SPEC[region.function], region.indent))
        taken = region.end
    out.extend(lines[taken:])
    stubs = "\n".join(out) + "\n"
    _check_generated(stubs, where)
    return stubs


def _check_generated(stubs: str, where: str) -> None:
    """What was made compiles, keeps no marker, and each exercise is docstring + stub."""
    try:
        tree = ast.parse(stubs)
    except SyntaxError as error:
        raise StubError(f"{where}: the stubs made from it do not compile (line {error.lineno}: "
                        f"{error.msg}): look at the blank lines and regions around it") from None
    left = [number for number, line in enumerate(stubs.splitlines(), 1) if _marker(line)]
    if left:
        raise StubError(f"{where}: a marker was left in the stubs (their line {left[0]})")
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name in SPEC:
            body = node.body[1:] if ast.get_docstring(node) is not None else node.body
            if len(body) != 1 or not isinstance(body[0], ast.Raise):
                raise StubError(f"{where}: {node.name}'s stub is not one raise statement")


def stale_stubs(solutions: Path = SOLUTION_FILE, stubs: Path = STUBS_FILE) -> str | None:
    """None when ``stubs`` is what :func:`generate_stubs` makes of ``solutions``, else the
    one line that says so and how to mend it."""
    wanted = generate_stubs(solutions.read_text(encoding="utf-8"), where=str(solutions))
    try:
        current = stubs.read_text(encoding="utf-8")
    except FileNotFoundError:
        current = None
    if current == wanted:
        return None
    return (f"{stubs}: not the stubs generated from {solutions}: run `{COMMAND}` (and commit "
            f"both files)")


def _edited_functions(path: Path) -> list[str]:
    """The exercise functions of ``path`` whose body is more than a raise (someone's work)."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except (OSError, SyntaxError, ValueError):
        return ["(the file does not compile)"]
    edited = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name in SPEC:
            body = node.body[1:] if ast.get_docstring(node) is not None else node.body
            if not (len(body) == 1 and isinstance(body[0], ast.Raise)):
                edited.append(node.name)
    return edited


def write_stubs(solutions: Path = SOLUTION_FILE, out: Path = STUBS_FILE,
                force: bool = False) -> bool:
    """Write the stubs made from ``solutions`` to ``out`` (atomically, keeping its mode);
    False when it already held them. Refuses to overwrite a file with code in an exercise
    function (someone's work) unless ``force``."""
    stubs = generate_stubs(solutions.read_text(encoding="utf-8"), where=str(solutions))
    if out.is_file():
        if out.read_text(encoding="utf-8") == stubs:
            return False
        edited = _edited_functions(out)
        if edited and not force:
            raise StubError(f"{out}: {', '.join(edited)} holds code, not a stub: not "
                            f"overwriting it (keep that work elsewhere, or pass --force)")
    mode = out.stat().st_mode & 0o777 if out.exists() else 0o644
    handle = tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=out.parent,
                                         prefix=f".{out.name}.", suffix=".tmp", delete=False)
    try:
        with handle:
            handle.write(stubs)
        os.chmod(handle.name, mode)
        os.replace(handle.name, out)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise
    return True


# ---------------------------------------------------------------------------------------------
# Command line

def register(subparsers) -> None:
    """Add ``stubs``: ``python -m workshop_lib stubs [--check] [--solutions F] [--out F]``."""
    stubs = subparsers.add_parser(
        "stubs", help="write workshop_lib/exercises.py from solutions/exercises.py (instructor)",
        description=f"Generate the student's stubs from the one solution source: each region "
                    f"between {BEGIN} and {END} becomes the exercise's raise "
                    f"NotImplementedError(...) (at the top level, nothing).")
    stubs.add_argument("--check", action="store_true",
                       help="write nothing; exit 1 when the stubs are not what would be "
                            "written")
    stubs.add_argument("--solutions", type=Path, default=SOLUTION_FILE, metavar="FILE",
                       help="the solution source (default: solutions/exercises.py)")
    stubs.add_argument("--out", type=Path, default=STUBS_FILE, metavar="FILE",
                       help="the stubs' file (default: workshop_lib/exercises.py)")
    stubs.add_argument("--force", action="store_true",
                       help="overwrite a file whose exercise functions hold code")
    stubs.set_defaults(handler=command_stubs)


def command_stubs(args: argparse.Namespace) -> int:
    if not args.solutions.is_file():
        raise StubError(f"{args.solutions}: not found: the stubs are made from the "
                        f"instructor's solutions")
    if not args.out.parent.is_dir():
        raise StubError(f"{args.out}: its folder {args.out.parent} does not exist")
    if args.check:
        problem = stale_stubs(args.solutions, args.out)
        print(problem or f"fresh:  {args.out} is generated from {args.solutions}")
        return 1 if problem else 0
    changed = write_stubs(args.solutions, args.out, force=args.force)
    print(f"wrote:  {args.out} from {args.solutions}" if changed else
          f"fresh:  {args.out} already is generated from {args.solutions}")
    return 0
