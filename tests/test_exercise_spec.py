"""Every exercise is one complete declaration (workshop_lib/model/exercise_spec.py), every
table the workbook looks an exercise up in is derived from it, and the handout's constants
are the ones the stubs' docstrings show (the stubs are generated from the solutions'
source: tests/test_stubs.py)."""

import ast
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from workshop_lib.checks import (
    cases,
    diagnoses,
    full_dataset,
    optional_diagnoses,
    outcome,
    reference,
)
from workshop_lib.model import exercise_spec, functions, handout
from workshop_lib.model.exercise_spec import FIGURE_CURVES, SPECS, ExerciseSpec

ROOT = Path(__file__).resolve().parents[1]
STUBS = ROOT / "workshop_lib" / "exercises.py"
HIDDEN = ROOT / "tests" / "hidden" / "hidden_checks.py"


def _functions_of(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}


@pytest.mark.parametrize("spec", SPECS, ids=lambda spec: spec.name)
def test_every_spec_is_complete(spec: ExerciseSpec):
    """Each field filled, each function it names found, with the parameters it declares."""
    assert spec.name and spec.section and spec.topic and spec.hint and spec.output.symbol
    assert spec.parameters and spec.hand_cases and spec.points
    stub = _functions_of(STUBS).get(spec.name)
    solution = _functions_of(ROOT / "solutions" / "exercises.py").get(spec.name)
    for where, node in (("workshop_lib/exercises.py", stub), ("solutions/exercises.py",
                                                              solution)):
        assert node is not None, f"{where} has no {spec.name}"
        assert tuple(a.arg for a in node.args.args) == spec.parameter_names, where
    assert f"section {spec.section.split()[0]}" in ast.get_docstring(stub) or spec.optional
    assert callable(getattr(diagnoses, spec.diagnosis, None)
                    or getattr(optional_diagnoses, spec.diagnosis, None)), spec.diagnosis
    ids = [case.case_id for case in spec.hand_cases]
    assert len(set(ids)) == len(ids)
    for case in spec.hand_cases:
        assert len(case.args) == len(spec.parameters) and case.description
        assert (case.expected is not None) == spec.optional, case.case_id
    if spec.optional:
        assert spec.full_dataset_check is None and not any(spec.points.values())
        assert spec.expected_figure is None          # no reference in the release to draw
    else:
        assert callable(getattr(full_dataset, spec.full_dataset_check, None))
        assert set(spec.kinds) == set(outcome.CHECK_KINDS)
        _assert_figure_is_drawable(spec)


def _assert_figure_is_drawable(spec: ExerciseSpec):
    """The expected-output figure names arrays the reference holds, a way of drawing them
    that teaching/expected.py knows, and a legend entry per array where it needs one."""
    shown = spec.expected_figure
    assert shown is not None, f"{spec.name}: a graded exercise needs its expected_figure"
    assert shown.title and shown.ylabel and shown.arrays
    assert set(shown.arrays) <= set(reference.EXACT_ARRAYS + reference.ROUNDED_ARRAYS)
    assert shown.curves in FIGURE_CURVES
    assert len(shown.labels) == (len(shown.arrays) if shown.curves == "sum" else 0)


def test_every_function_the_checks_offer_is_named_by_a_spec():
    """No diagnosis, full-dataset check or hidden-check builder that no spec uses; every
    exercise has exactly one hidden-check builder, registered under its name."""
    named = {spec.diagnosis for spec in SPECS}
    assert {n for module in (diagnoses, optional_diagnoses)
            for n, _ in inspect.getmembers(module, inspect.isfunction)
            if n.startswith("_diagnose")} == named
    assert {n for n in vars(full_dataset) if n.endswith("_on_dataset") and n[0] != "_"} == {
        spec.full_dataset_check for spec in SPECS if spec.full_dataset_check}
    from workshop_lib.grading.hidden import load_hidden_module

    hidden = load_hidden_module(HIDDEN)
    assert set(hidden.BUILDERS) == {spec.name for spec in SPECS}
    builders = {n for n, node in _functions_of(HIDDEN).items()
                if any(ast.unparse(d).startswith("builds(") for d in node.decorator_list)}
    assert builders == {b.__name__ for b in hidden.BUILDERS.values()}


def test_the_tables_are_views_of_the_specs():
    graded = [spec.name for spec in SPECS if not spec.optional]
    assert functions.EXERCISE_NAMES == tuple(graded)
    assert functions.OPTIONAL_EXERCISES == ("excitation_from_emg",)
    assert set(functions.EXERCISE_SECTIONS) == {spec.name for spec in SPECS}
    assert list(cases.HAND_CASES) == graded
    assert [c.check_id for c in outcome.visible_checks()] == [
        f"{name}.{kind}" for name in graded for kind in outcome.CHECK_KINDS]
    # Nothing else in the package declares an exercise's name as a key of a table.
    package = ROOT / "workshop_lib"
    declared = re.compile(r'^\s*"(%s)"\s*:' % "|".join(spec.name for spec in SPECS), re.M)
    offenders = [str(path.relative_to(ROOT)) for path in package.rglob("*.py")
                 if declared.search(path.read_text(encoding="utf-8"))
                 and path.name != "diagnoses.py"]   # its DIAGNOSE tables: another issue's
    assert not offenders, offenders
    # Nor keeps a table beside the specs in their order (zip(EXERCISE_NAMES, (...))), nor, in
    # teaching/, draws or says something per exercise by comparing with its name.
    parallel = re.compile(r"zip\((EXERCISE_NAMES|SPECS|GRADED_SPECS|SPEC)\b")
    by_name = re.compile(r'[!=]= "(%s)"' % "|".join(spec.name for spec in SPECS))
    offenders = [str(path.relative_to(ROOT)) for path in package.rglob("*.py")
                 if parallel.search(path.read_text(encoding="utf-8"))
                 or (path.parent.name == "teaching"
                     and by_name.search(path.read_text(encoding="utf-8")))]
    assert not offenders, offenders


def test_the_stubs_docstrings_show_the_handouts_constants():
    stubs = _functions_of(STUBS)
    activation = ast.get_docstring(stubs["activation_increment"])
    g = handout.g
    shape = f"({g(handout.TAU_SHAPE_OFFSET)} + {g(handout.TAU_SHAPE_SLOPE)}a)"
    assert activation.count(shape) == 2, activation
    assert rf"\tau_{{act}} = {g(handout.TAU_ACTIVATION_S)}` s" in activation
    assert rf"\tau_{{deact}} = {g(handout.TAU_DEACTIVATION_S)}` s" in activation
    force_length = ast.get_docstring(stubs["force_length_factor"])
    assert rf"{{{g(handout.FL_WIDTH)}}}\right)^2" in force_length
    assert rf"l_0(a) = 1 + {g(handout.FL_OPTIMUM_SHIFT)}\,(1 - a)" in force_length


def test_the_solution_follows_the_handouts_constants():
    """The solution's constants are handout.py's (written out: the file is graded as a
    submission in the grading tests, where reading the workbook's files is forbidden), and its
    activation increment and force-length curve follow them where each constant alone decides
    the value."""
    from solutions import exercises

    for name in ("TAU_ACTIVATION_S", "TAU_DEACTIVATION_S", "TAU_SHAPE_OFFSET",
                 "TAU_SHAPE_SLOPE", "FL_WIDTH", "FL_OPTIMUM_SHIFT"):
        assert getattr(exercises, name) == getattr(handout, name), name
    da = exercises.activation_increment(1.0, 0.0, 1.0)
    assert da == pytest.approx(1.0 / (handout.TAU_ACTIVATION_S * handout.TAU_SHAPE_OFFSET))
    da = exercises.activation_increment(0.0, 1.0, 1.0)
    assert da == pytest.approx(-(handout.TAU_SHAPE_OFFSET + handout.TAU_SHAPE_SLOPE)
                               / handout.TAU_DEACTIVATION_S)
    optimum = 1 + handout.FL_OPTIMUM_SHIFT
    assert exercises.force_length_factor(optimum, 0.0) == 1.0
    assert exercises.force_length_factor(optimum + handout.FL_WIDTH, 0.0) == pytest.approx(
        np.exp(-1.0))


def test_specs_are_frozen():
    with pytest.raises(AttributeError):
        exercise_spec.SPECS[0].section = "9"
