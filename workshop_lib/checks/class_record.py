"""Every ``check()`` on the class's JupyterHub reports its outcome to the instructor's live view
(``hub/class_view.py``): exercise, status, points and the diagnosis's short text, never the
student's code.

It reports only where the hub says where (``$WORKSHOP_CLASS_VIEW_URL``, set for every
student's server by ``hub/class_view_config.py``) and with the student's own server token
(``$JUPYTERHUB_API_TOKEN``): the service learns who posted from the hub, not from the record.
Elsewhere (a laptop, JupyterLite) nothing is recorded and nothing is spent. A report never
delays or changes a check: it is sent by a background thread, once, with a short timeout,
and any failure is dropped.
"""

from __future__ import annotations

import json
import os
import re
import threading
import urllib.request

#: Where the hub's service takes records (unset: record nothing).
CLASS_VIEW_URL_ENV_VAR = "WORKSHOP_CLASS_VIEW_URL"
#: The student's server token, from JupyterHub.
TOKEN_ENV_VAR = "JUPYTERHUB_API_TOKEN"
#: One attempt, at most this long (s), off the check's own thread.
REPORT_TIMEOUT_S = 2.0
#: Longest diagnosis text sent (the service bounds it again).
MAX_DIAGNOSIS = 160
#: Numbers in a message (expected vs got values) are left out of the diagnosis text, so that
#: one mistake made by many students reads as one diagnosis on the instructor's page.
NUMBER = re.compile(r"[-+]?\d[\d.]*(?:[eE][-+]?\d+)?")
#: Clauses of a check's message that say where it failed, not what is wrong (the diagnosis is
#: the first clause after them): "7 of 8 hand-made cases wrong", "differs on the full
#: dataset (Input_data)", "for sample 0 (t = 0 s), ...".
WHERE_CLAUSE = re.compile(r"^(# of # hand-made cases? wrong|differs on the full dataset|"
                          r"for sample #)")


def diagnosis_text(result) -> str:
    """The short text of a failed check's diagnosis: the first clause of its message that
    names the mistake (``tau for emg > a is wrong``), numbers masked; empty when passed."""
    if result.passed:
        return ""
    clauses = [NUMBER.sub("#", clause).strip()
               for clause in re.split(r": |; ", result.message) if clause.strip()]
    named = [clause for clause in clauses if not WHERE_CLAUSE.match(clause)]
    text = (named or clauses or [""])[0]
    return " ".join(text.split())[:MAX_DIAGNOSIS]


def records_of(results) -> list[dict]:
    """The records of one ``check()``'s results: one per exercise, its worst check's outcome."""
    by_exercise: dict[str, list] = {}
    for result in results:
        by_exercise.setdefault(result.function, []).append(result)
    records = []
    for exercise, checks in by_exercise.items():
        failed = [result for result in checks if not result.passed]
        worst = failed[0] if failed else checks[0]
        records.append({
            "exercise": exercise,
            "status": worst.status,
            "points": round(sum(result.points_earned for result in checks), 2),
            "max_points": round(sum(result.points for result in checks), 2),
            "diagnosis": diagnosis_text(worst),
        })
    return records


def report_checks(results) -> threading.Thread | None:
    """Send the records of ``results`` to the class view, in the background; None (and no
    cost) where the hub has not configured one. Returns the sending thread (tests join it)."""
    url = os.environ.get(CLASS_VIEW_URL_ENV_VAR)
    token = os.environ.get(TOKEN_ENV_VAR)
    if not url or not token or not results:
        return None
    body = json.dumps(records_of(results)[:16]).encode("utf-8")
    request = urllib.request.Request(url, data=body, method="POST", headers={
        "Authorization": f"token {token}", "Content-Type": "application/json"})
    try:
        thread = threading.Thread(target=_send, args=(request,), daemon=True,
                                  name="class-view-report")
        thread.start()
    except RuntimeError:            # no threads here (Pyodide): no report
        return None
    return thread


def _send(request) -> None:
    try:
        with urllib.request.urlopen(request, timeout=REPORT_TIMEOUT_S) as response:
            response.read(1024)
    except Exception:  # noqa: BLE001 - a lost report must never reach the student's check
        pass
