"""The one list of a submission's statuses: the gradebook's ``status`` column, worst first,
what each means to the student, and which of them a child process can reach."""

from __future__ import annotations

import enum


class Status(enum.StrEnum):
    """A gradebook ``status`` word (a str: it compares and formats as its value)."""

    FORBIDDEN = "forbidden"
    PROTOCOL_ERROR = "protocol-error"
    TIMEOUT = "timeout"
    #: The submission's total budget (all its sandboxes and restarts) ran out (the
    #: ``sandbox`` branch's --budget, issue 23 finding 7).
    TIMEOUT_BUDGET = "timeout: total budget"
    MEMORY = "memory"
    CRASH = "crash"
    SYNTAX_ERROR = "syntax-error"
    IMPORT_ERROR = "import-error"
    MISSING_FILE = "missing-file"
    NOT_GRADED_SYMLINK = "not-graded: symlink"
    NOT_GRADED_DOT_NAMED = "not-graded: dot-named"
    NOT_GRADED_DUPLICATE = "not-graded: duplicate"
    NOT_GRADED_NAME_NOT_UTF8 = "not-graded: name-not-utf8"
    NOT_GRADED_SPECIAL_FILE = "not-graded: special-file"
    NOT_GRADED_UNREADABLE = "not-graded: unreadable"
    INVALID_RESULT = "invalid-result"
    OUTPUT_LIMIT = "output-limit"
    OK = "ok"


#: status -> what it means, for the student's feedback; in order, worst first (a row shows
#: the worst that happened to its submission).
STATUS_TEXT: dict[Status, str] = {
    Status.FORBIDDEN: "your code tried to do something not allowed while grading (e.g. read "
                      "files outside your submission)",
    Status.PROTOCOL_ERROR: "your code interfered with the grader's communication with it, "
                           "so it was stopped",
    Status.TIMEOUT: "a function ran past the time limit and was stopped",
    Status.TIMEOUT_BUDGET: "your code used up the total time allowed for one submission, "
                           "so the checks not yet run score 0",
    Status.MEMORY: "your code ran out of memory",
    Status.CRASH: "your code stopped the Python process (e.g. sys.exit or os._exit)",
    Status.SYNTAX_ERROR: "exercises.py does not parse, so nothing could run",
    Status.IMPORT_ERROR: "importing exercises.py failed, so nothing could run",
    Status.MISSING_FILE: "no exercises.py was found in your submission",
    Status.NOT_GRADED_SYMLINK: "your submission is a symbolic link, so it was not graded",
    Status.NOT_GRADED_DOT_NAMED: "your submission's name starts with a dot, so it was not "
                                 "graded",
    Status.NOT_GRADED_DUPLICATE: "two entries of the class give your name, so neither was "
                                 "graded",
    Status.NOT_GRADED_NAME_NOT_UTF8: "your submission's name is not valid UTF-8 text, so it "
                                     "was not graded",
    Status.NOT_GRADED_SPECIAL_FILE: "your submission is neither a folder nor a .zip file "
                                    "(e.g. a pipe or a device), so it was not graded",
    Status.NOT_GRADED_UNREADABLE: "your submission could not be read (within the grader's "
                                  "limits), so it was not graded",
    Status.INVALID_RESULT: "a function returned something that is not usable as numbers "
                           "(e.g. an int too large for a float)",
    Status.OUTPUT_LIMIT: "your code printed more than 1 MB; the rest was dropped (remove the "
                         "print calls from the exercise functions)",
    Status.OK: "your code ran to the end",
}
#: Every status word, worst first.
STATUSES: tuple[Status, ...] = tuple(STATUS_TEXT)
#: The statuses a submission's process can end in (the rest are decided before it starts).
PROCESS_STATUSES: tuple[Status, ...] = (
    Status.FORBIDDEN, Status.PROTOCOL_ERROR, Status.TIMEOUT, Status.MEMORY, Status.CRASH,
    Status.INVALID_RESULT, Status.OUTPUT_LIMIT, Status.OK)


def worst(*statuses: str) -> Status:
    """The worst of the given statuses (the one a gradebook row shows)."""
    return min((Status(status) for status in statuses), key=STATUSES.index)
