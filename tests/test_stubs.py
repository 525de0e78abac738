"""The student's stubs are generated from the one solution source (workshop_lib/delivery/
stubs.py): the committed workshop_lib/exercises.py is what the generator makes, what it makes
is what a student needs (the docstrings, a stub the checks call "not implemented yet"), no
line of an answer survives, and a solution file it cannot turn into stubs is one line."""

import ast
import os
import shutil
import stat
from pathlib import Path

import pytest

from workshop_lib import cli
from workshop_lib.checks import run_checks
from workshop_lib.checks.outcome import CheckStatus
from workshop_lib.delivery import stubs
from workshop_lib.delivery.release import build_release, find_leaks
from workshop_lib.errors import WorkshopError
from workshop_lib.model.exercise_spec import SPECS
from workshop_lib.model.functions import functions_from_file

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions" / "exercises.py"
STUBS = ROOT / "workshop_lib" / "exercises.py"


def test_the_committed_stubs_are_generated_from_the_solutions():
    """Fails when someone edits one of the two files and not the other: the message says
    which command mends it."""
    problem = stubs.stale_stubs(SOLUTIONS, STUBS)
    assert problem is None, problem


def test_a_stale_file_is_named_with_the_command(tmp_path):
    solutions, out = tmp_path / "solutions.py", tmp_path / "exercises.py"
    source = SOLUTIONS.read_text(encoding="utf-8")
    solutions.write_text(source.replace("Handout: F_L_function.m.", "Handout: F_L.m.", 1),
                         encoding="utf-8")
    shutil.copy(STUBS, out)
    problem = stubs.stale_stubs(solutions, out)
    assert problem and f"run `{stubs.COMMAND}`" in problem and str(out) in problem


def _functions(text):
    return {node.name: node for node in ast.parse(text).body
            if isinstance(node, ast.FunctionDef)}


def test_each_stub_is_the_solutions_docstring_and_the_raise():
    made = stubs.generate_stubs(SOLUTIONS.read_text(encoding="utf-8"))
    solution, stub = _functions(SOLUTIONS.read_text(encoding="utf-8")), _functions(made)
    assert ast.get_docstring(ast.parse(made)) == ast.get_docstring(ast.parse(
        SOLUTIONS.read_text(encoding="utf-8")))
    for spec in SPECS:
        assert ast.get_docstring(stub[spec.name]) == ast.get_docstring(solution[spec.name])
        docstring, raised = stub[spec.name].body
        assert isinstance(raised, ast.Raise)
        assert ast.unparse(raised) == (f"raise NotImplementedError({stubs.stub_message(spec)!r})")
    assert max(len(line) for line in made.splitlines()) <= 100      # ruff's line length


def test_no_line_of_an_answer_survives():
    """Every code line inside a solution region (the constants and notes included) is gone,
    and so are the markers."""
    source = SOLUTIONS.read_text(encoding="utf-8").splitlines()
    made = stubs.generate_stubs("\n".join(source) + "\n").splitlines()
    inside, region = set(), False
    for line in source:
        if line.strip() in stubs.MARKERS:
            region = line.strip() == stubs.BEGIN
            continue
        if region and line.strip():
            inside.add(line.strip())
    assert len(inside) > 10
    assert not inside & {line.strip() for line in made}
    assert not any(line.strip() in stubs.MARKERS for line in made)


def test_what_it_makes_is_what_the_checks_call_not_implemented(tmp_path, dataset):
    out = tmp_path / "exercises.py"
    out.write_text(stubs.generate_stubs(SOLUTIONS.read_text(encoding="utf-8")),
                   encoding="utf-8")
    functions = functions_from_file(out, "_generated_stubs")
    for spec in SPECS:
        with pytest.raises(NotImplementedError) as raised:
            getattr(functions, spec.name)(*spec.hand_cases[0].args)
        assert str(raised.value) == stubs.stub_message(spec)
        assert str(raised.value).endswith(
            f"not implemented yet: edit workshop_lib/exercises.py, function {spec.name}")
        if not spec.optional:
            results = run_checks(spec.name, getattr(functions, spec.name), dataset)
            assert {result.status for result in results} == {CheckStatus.NOT_IMPLEMENTED}


# --- a solution file that cannot become stubs: one line, the file and the line ---------------

FIRST_BODY = "    ### BEGIN SOLUTION\n    shape = TAU_SHAPE_OFFSET"


@pytest.mark.parametrize("edit, words", [
    (lambda s: "".join(s.rsplit("    ### END SOLUTION\n", 1)), "without its ### END SOLUTION"),
    (lambda s: s.replace("### BEGIN SOLUTION\n# The reference", "# The reference", 1),
     "### END SOLUTION without a ### BEGIN SOLUTION"),
    (lambda s: s.replace(FIRST_BODY, FIRST_BODY.replace(
        "    shape", "    ### BEGIN SOLUTION\n    shape"), 1), "inside the region opened"),
    (lambda s: s.replace("    ### END SOLUTION\n", "    ### END SOLUTION\n    return 0\n", 1),
     "a line of activation_increment outside its solution region"),
    (lambda s: s.replace("    ### BEGIN SOLUTION\n    shape", "    shape", 1).replace(
        "    ### END SOLUTION\n", "", 1), "has 0 solution regions"),
    (lambda s: s.replace("def muscle_torques(", "def muscle_torque(", 1),
     "no function muscle_torques"),
    (lambda s: s + "\n\ndef helper(x):\n    ### BEGIN SOLUTION\n    return x\n"
                   "    ### END SOLUTION\n", "in helper, which is not an exercise function"),
    (lambda s: s.replace("    ### END SOLUTION\n", "### END SOLUTION\n", 1), "is not indented"),
    (lambda s: s.replace("def activation_increment(emg, a, dt):\n",
                         "def activation_increment(emg, a, dt):\n    ### BEGIN SOLUTION\n",
                         1).replace(FIRST_BODY, "    shape = TAU_SHAPE_OFFSET", 1),
     "docstring is inside its solution region"),
    (lambda s: s.replace("def muscle_torques(L, F_M):", "def muscle_torques(L, F_M:", 1),
     "a syntax error"),
])
def test_a_solution_file_it_cannot_use_is_one_line(edit, words, tmp_path):
    source = edit(SOLUTIONS.read_text(encoding="utf-8"))
    assert source != SOLUTIONS.read_text(encoding="utf-8"), "the edit changed nothing"
    with pytest.raises(stubs.StubError) as raised:
        stubs.generate_stubs(source, where="solutions/exercises.py")
    message = str(raised.value)
    assert words in message and message.startswith("solutions/exercises.py")
    assert "\n" not in message and isinstance(raised.value, WorkshopError)


# --- the command -----------------------------------------------------------------------------

def test_the_command_writes_checks_and_keeps_the_mode(tmp_path, capsys):
    out = tmp_path / "exercises.py"
    out.write_text("def activation_increment(emg, a, dt):\n    raise NotImplementedError\n",
                   encoding="utf-8")
    os.chmod(out, 0o640)
    arguments = ["stubs", "--solutions", str(SOLUTIONS), "--out", str(out)]
    assert cli.main([*arguments, "--check"]) == 1
    assert f"run `{stubs.COMMAND}`" in capsys.readouterr().out
    assert cli.main(arguments) == 0
    assert out.read_text(encoding="utf-8") == STUBS.read_text(encoding="utf-8")
    assert stat.S_IMODE(out.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["exercises.py"]    # no temporary left
    assert cli.main([*arguments, "--check"]) == 0
    assert cli.main(arguments) == 0 and "already" in capsys.readouterr().out


def test_the_commands_bad_paths_are_one_line(tmp_path, capsys):
    assert cli.main(["stubs", "--solutions", str(tmp_path / "none.py")]) == 2
    assert capsys.readouterr().err == (f"error: {tmp_path / 'none.py'}: not found: the stubs "
                                       f"are made from the instructor's solutions\n")
    out = tmp_path / "no" / "exercises.py"
    assert cli.main(["stubs", "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"error: {out}: its folder {out.parent} does not exist\n"


def test_the_command_never_overwrites_someones_work(tmp_path, capsys):
    out = tmp_path / "exercises.py"
    shutil.copy(SOLUTIONS, out)                      # an instructor trying the answers out
    before = out.read_bytes()
    assert cli.main(["stubs", "--solutions", str(SOLUTIONS), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"error: {out}: activation_increment, ") and "--force" in error
    assert out.read_bytes() == before
    assert cli.main(["stubs", "--solutions", str(SOLUTIONS), "--out", str(out), "--force"]) == 0
    assert out.read_text(encoding="utf-8") == STUBS.read_text(encoding="utf-8")


def test_the_release_refuses_stale_stubs_and_finds_a_marker(tmp_path):
    """A release (or a JupyterLite site) of stubs the solutions no longer make is refused
    before anything is built; a marker line in a shipped file is a leak."""
    root = tmp_path / "tree"
    (root / "solutions").mkdir(parents=True)
    (root / "workshop_lib").mkdir()
    shutil.copy(SOLUTIONS, root / "solutions" / "exercises.py")
    (root / "workshop_lib" / "exercises.py").write_text(
        STUBS.read_text(encoding="utf-8").replace("(section 3)", "(section three)"),
        encoding="utf-8")
    with pytest.raises(WorkshopError) as raised:
        build_release(tmp_path / "out", project_root=root)
    assert "not the stubs generated from" in str(raised.value)
    assert not (tmp_path / "out").exists()
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "helper.py").write_text(f"x = 1\n    {stubs.BEGIN}\n", encoding="utf-8")
    assert find_leaks(shipped, ["never there"]) == [("helper.py", stubs.BEGIN)]
