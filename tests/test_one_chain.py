"""The model chain is written once (workshop_lib.model.chain.simulate): the notebooks, the
checks' reference, the explorers, the grader's references and the command line give the same
arrays, bit for bit, and no other module multiplies F0M by anything."""

import ast
from pathlib import Path

import numpy as np

from workshop_lib import cli, simulate
from workshop_lib.checks.reference import ROUNDED_OUTPUTS, compute_dataset_case
from workshop_lib.grading.hidden import reference_intermediates
from workshop_lib.model.chain import STAGES
from workshop_lib.teaching.explorers import _ModelRuns
from workshop_lib.teaching.notebook import run

PACKAGE = Path(__file__).resolve().parents[1] / "workshop_lib"
#: The only modules that may multiply F0M: the chain itself and its stiffness estimates.
CHAIN_MODULES = {PACKAGE / "model" / "chain.py", PACKAGE / "model" / "stiffness.py"}


def same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_notebook_path_equals_simulate(dataset, solution_functions):
    direct = simulate(dataset, solution_functions)
    in_notebook = run(dataset, solution_functions)
    for name in ("activation", "l_norm", "force_length", "muscle_force", "torque_flexion",
                 "torque_deviation", "stiffness_flexion_analytic", "stiffness_flexion_fd"):
        assert same_bits(getattr(direct, name), getattr(in_notebook, name)), name


def test_each_stage_stops_there_and_agrees_with_the_whole_chain(dataset, solution_functions):
    whole = simulate(dataset, solution_functions)
    last_field = {"activation": "activation", "fibre_length": "l_norm",
                  "force_length": "force_length", "force": "muscle_force",
                  "torque": "torque_flexion", "stiffness": "stiffness_flexion_analytic"}
    for until in STAGES:
        partial = run(dataset, solution_functions, until=until)
        assert same_bits(getattr(partial, last_field[until]), getattr(whole, last_field[until]))
        later = STAGES[STAGES.index(until) + 1:]
        assert all(getattr(partial, last_field[stage]) is None for stage in later), until
    assert run(dataset, solution_functions, until="fibre_length").activation is None


def test_reference_path_is_the_chain_rounded(dataset, solution_functions):
    case = compute_dataset_case(dataset, solution_functions)
    whole = simulate(dataset, solution_functions)
    assert same_bits(case.expected["emg"], whole.emg)
    assert same_bits(case.expected["activation"], whole.activation)
    # The first rounded stage is the chain's own value, rounded to float32.
    rounded = whole.l_norm.astype(np.float32).astype(np.float64)
    assert same_bits(case.expected["l_norm"], rounded)
    again = simulate(dataset, solution_functions, "torque", after_exercise=lambda name, value:
                     value.astype(np.float32).astype(np.float64) if name in ROUNDED_OUTPUTS
                     else value)
    assert same_bits(case.expected["force_length"], again.force_length)
    assert same_bits(case.expected["torque_flexion"], again.torque_flexion_muscles)


def test_grader_and_explorer_paths_equal_simulate(dataset, solution_functions):
    whole = simulate(dataset, solution_functions)
    graders = reference_intermediates(dataset, solution_functions)
    for name in ("emg", "activation", "muscle_activation", "l_norm", "muscle_force"):
        assert same_bits(graders[name], getattr(whole, name)), name
    runs = _ModelRuns(dataset, solution_functions)
    activation = runs.activation(solution_functions.activation_increment)
    assert same_bits(activation, whole.activation)
    assert same_bits(runs.flexion_torque(activation), whole.torque_flexion)


def test_command_line_writes_the_chains_arrays(tmp_path, data_dir, solution_functions,
                                               dataset, capsys):
    """`run`'s own code (cli.main, in this process; tests/test_cli_run.py runs the command
    in a process of its own)."""
    out = tmp_path / "run.npz"
    code = cli.main(["run", "--data", str(data_dir), "--model", "solution", "--out",
                     str(out)])
    assert code == 0, capsys.readouterr().err
    whole = simulate(dataset, solution_functions)
    with np.load(out) as written:
        for name in ("emg", "activation", "l_norm", "force_length", "muscle_force",
                     "torque_flexion", "torque_deviation", "stiffness_flexion_analytic"):
            assert same_bits(written[name], getattr(whole, name)), name


def _multiplies_f0m(node):
    def names_f0m(side):
        while isinstance(side, ast.Subscript):
            side = side.value
        return ((isinstance(side, ast.Name) and side.id == "F0M")
                or (isinstance(side, ast.Attribute) and side.attr == "F0M"))
    return (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult)
            and (names_f0m(node.left) or names_f0m(node.right)))


def test_no_other_module_multiplies_f0m():
    found = []
    for path in PACKAGE.rglob("*.py"):
        if path in CHAIN_MODULES:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if _multiplies_f0m(node):
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    assert not found, f"F0M multiplied outside the chain: {found}"


def test_the_f0m_finder_finds_a_product():
    tree = ast.parse("force = dataset.F0M[columns] * a * fl\nforce = a * F0M")
    assert sum(_multiplies_f0m(node) for node in ast.walk(tree)) == 2
