"""Instant checks: compare an exercise function with the reference and say *what* differs.

A check is data: :func:`run_checks` returns :class:`CheckResult` objects (passed, score,
points, message, hint) that the notebook prints (:func:`check` wraps them in a
:class:`CheckReport` that renders as text and HTML) and the grader writes to its gradebook.
The checks never raise and never show a traceback: a stub, an exception, a wrong shape, NaN,
``if`` on an array or an input modified in place each become a failed result whose message
names the problem.

Visible checks and their points (see :func:`visible_checks`), for each of the four exercise
functions ``F`` of :data:`workshop_lib.model.EXERCISE_NAMES`:

- ``F.hand_cases`` (2 points): the small hand-made cases of :data:`HAND_CASES` (scalars, the
  two muscle groups, small matrices); score = fraction of the cases right.
- ``F.full_dataset`` (2 points): the function on every sample of the dataset (N x 2 or
  N x 43), given the reference's own inputs so that errors do not cascade; for
  ``activation_increment`` half is the vectorised increment and half the Euler trajectory of
  :func:`workshop_lib.model.chain.integrate_activation`, for ``muscle_torques`` half flexion and
  half deviation; score = fraction of the elements right.
- ``F.inputs_unchanged`` (1 point): the function does not modify its input arrays in place.

Total: 5 points per function, 20 in all. A stub gives every check of its function the same
message, "not implemented yet: edit workshop_lib/exercises.py, function F", so the gradebook
keeps one column per check; the report prints it as one line.

The reference comes from :func:`workshop_lib.checks.reference.load_reference`: live from
``solutions/`` in the instructor's tree, else the baked bundle of the student release. When the
dataset is not in the baked bundle, the full-dataset check is *skipped* (score 0, status
``skipped``) and the report says the hand-made cases were checked only.

What runs for each exercise, and for how many points, is its spec's
(:data:`workshop_lib.model.exercise_spec.SPECS`); the optional exercise (notebook 08) gets its
hand-made cases only, worth 0 points.

The package, one job a module: :mod:`.outcome` (the result type, statuses and
:class:`Finding`), :mod:`.cases` (the specs' parameters, symbols, hints and hand-made cases,
by name), :mod:`.calling` (calling student code safely), :mod:`.compare` (the tolerance and
the messages), :mod:`.diagnoses` (naming typical mistakes), :mod:`.full_dataset` (each
exercise's full-dataset check), :mod:`.exercise_checks` (:func:`run_checks`),
:mod:`.reference` (the expected values, live or baked) and :mod:`.report` (:func:`check`).
"""

from .exercise_checks import run_checks
from .outcome import CHECK_KINDS, CheckResult, CheckStatus, Finding, visible_checks
from .report import CheckReport, check, check_all

__all__ = ["CHECK_KINDS", "CheckReport", "CheckResult", "CheckStatus", "Finding", "check",
           "check_all", "run_checks", "visible_checks"]
