"""What a check says: :class:`CheckResult`, the one result type of the notebook's checks and
of the grader's gradebook (visible and hidden checks alike), the statuses it can have
(:class:`CheckStatus`) and :class:`Finding`, a (message, hint) pair."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, NamedTuple

from ..model.exercise_spec import GRADED_SPECS, SPEC, VISIBLE_POINTS
from ..model.student_code import STUDENT_FILE


class CheckStatus(enum.StrEnum):
    """Statuses of a :class:`CheckResult`; each is its plain string (``"passed"``), as the
    gradebook and JSON hold it."""

    PASSED = "passed"
    FAILED = "failed"
    #: The function is still the stub.
    NOT_IMPLEMENTED = "not_implemented"
    #: Not run: no dataset, or a dataset the baked reference does not know.
    SKIPPED = "skipped"
    #: No reference to compare with (or an internal error of the checks).
    UNAVAILABLE = "unavailable"


class Finding(NamedTuple):
    """What a check or a diagnosis found: one line saying what differs, one towards the fix."""

    message: str
    hint: str


#: Points of each visible check of a graded exercise, by kind (the gradebook's columns).
POINTS: dict[str, float] = VISIBLE_POINTS
CHECK_KINDS: tuple[str, ...] = tuple(POINTS)
CHECK_LABELS = {"hand_cases": "hand-made cases", "full_dataset": "full dataset",
                "inputs_unchanged": "inputs unchanged"}


# ---------------------------------------------------------------------------------------------
# Results


@dataclass(init=False)
class CheckResult:
    """The outcome of one check of one exercise function.

    Attributes
    ----------
    check_id : str
        ``"<function>.<kind>"``, e.g. ``"force_length_factor.hand_cases"`` (a gradebook column).
    function : str
        The exercise function checked.
    score : float
        Fraction of the points earned, 0..1.
    points : float
        The check's points (see :data:`POINTS`).
    message : str
        One line: what matched, or what differs (element, expected vs got).
    hint : str
        One line towards the fix (empty when passed).
    status : CheckStatus
        ``passed``, ``failed``, ``not_implemented``, ``skipped`` (not run: no dataset or not in
        the baked reference) or ``unavailable`` (no reference to compare with);
        :attr:`passed` follows from it.
    details : dict
        Plain values for the report (numbers of cases, dataset shape, the figure reproduced).
    visible : bool
        False for a hidden check of the grader: its feedback shows pass/fail and points only.
    """

    check_id: str
    function: str
    score: float
    points: float
    message: str
    hint: str
    status: CheckStatus
    details: dict[str, Any]
    visible: bool

    def __init__(self, check_id: str, function: str, passed: bool, score: float,
                 points: float, message: str, hint: str = "",
                 status: CheckStatus | str | None = None,
                 details: dict[str, Any] | None = None, visible: bool = True) -> None:
        """``passed`` gives the status when ``status`` is not given; a status that says
        otherwise (``passed=True`` with ``status="failed"``) is a ValueError."""
        status = CheckStatus(status) if status else (
            CheckStatus.PASSED if passed else CheckStatus.FAILED)
        if bool(passed) != (status is CheckStatus.PASSED):
            raise ValueError(f"{check_id}: passed={passed} contradicts status {status}")
        self.check_id, self.function, self.points = check_id, function, float(points)
        self.score = float(min(1.0, max(0.0, score)))
        self.message, self.hint, self.status = message, hint, status
        self.details = dict(details or {})
        self.visible = visible

    @property
    def passed(self) -> bool:
        """True when the status is ``passed``."""
        return self.status is CheckStatus.PASSED

    @property
    def points_earned(self) -> float:
        """Points earned, score x points, to the gradebook's two decimals; a check that did not
        pass never rounds up to its full points (0.9977 of 2 is 1.99, not 2)."""
        earned = round(self.score * self.points, 2)
        if not self.passed and self.points > 0 and earned >= self.points:
            earned = round(self.points - 0.01, 2)
        return earned

    @property
    def kind(self) -> str:
        return self.check_id.rsplit(".", 1)[-1]

    def to_dict(self) -> dict[str, Any]:
        """Plain values (the status as its string), as JSON holds them."""
        return {"check_id": self.check_id, "function": self.function, "passed": self.passed,
                "score": self.score, "points": self.points, "message": self.message,
                "hint": self.hint, "status": str(self.status), "details": dict(self.details),
                "visible": self.visible}


class VisibleCheck(NamedTuple):
    """A visible check as the gradebook lists it: its column, function, points and label."""

    check_id: str
    function: str
    points: float
    label: str


def visible_checks() -> list[VisibleCheck]:
    """Every visible check of the graded exercises, in gradebook order."""
    return [VisibleCheck(f"{spec.name}.{kind}", spec.name, points, CHECK_LABELS[kind])
            for spec in GRADED_SPECS for kind, points in spec.points.items()]


def result_for(name: str, kind: str, passed: bool, score: float, message: str,
               hint: str = "", status: CheckStatus | None = None,
               **details: Any) -> CheckResult:
    """The result of the check ``kind`` of the exercise ``name``, worth its spec's points."""
    return CheckResult(f"{name}.{kind}", name, bool(passed), score, SPEC[name].points[kind],
                       message, "" if passed else hint, status, details)


def same_for_all_checks(name: str, message: str, hint: str,
                        status: CheckStatus) -> list[CheckResult]:
    """The same failed result for every check of a function (stub, missing, no reference)."""
    kinds = SPEC[name].kinds if name in SPEC else CHECK_KINDS
    return [CheckResult(f"{name}.{kind}", name, False, 0.0,
                        SPEC[name].points[kind] if name in SPEC else POINTS[kind],
                        message, hint, status) for kind in kinds]


def not_implemented_results(name: str) -> list[CheckResult]:
    return same_for_all_checks(
        name, f"not implemented yet: edit {STUDENT_FILE}, function {name}",
        f"replace the `raise NotImplementedError(...)` line of {name} (section "
        f"{SPEC[name].section}) with your code", CheckStatus.NOT_IMPLEMENTED)
