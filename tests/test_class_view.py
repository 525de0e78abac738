"""The instructor's live view of the class (issue 26): every check() reports to the hub's
class-view service with the student's own token; instructors see it live, students are refused.

The fast tests run the service's record parsing and summary, and the kernel side's reporter
against a real local HTTP server (no hub); the slow test runs a real hub with real kernels and
Chromium logged in as the instructor.
"""

import http.server
import json
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "hub"))
# The service runs in the hub's environment (hub/requirements-hub.txt; .ci/run installs it).
pytest.importorskip("jupyterhub", reason="jupyterhub is not installed (pip install -r "
                                         "hub/requirements-hub.txt): the class-view service "
                                         "and its reporter are tested with it")

import class_view  # noqa: E402 (hub/, beside the hub's config)

# --- the service's records and summary -------------------------------------------------------

def _post(records):
    return json.dumps(records).encode()


def test_a_record_is_the_token_owners_whatever_the_body_says():
    body = _post([{"exercise": "muscle_torques", "status": "failed", "points": 1,
                   "max_points": 5, "diagnosis": "summed over muscles", "student": "bob"}])
    (record,) = class_view.parse_records(body, "alice", 100.0)
    assert record.student == "alice" and record.time == 100.0


@pytest.mark.parametrize("body, words", [
    (b"x" * (class_view.MAX_BODY_BYTES + 1), "body over"),
    (b"{not json", "expected JSON"),
    (_post([]), "a list of 1 to"),
    (_post([{"exercise": "<script>", "status": "failed", "points": 0, "max_points": 5}]),
     "expected a function name"),
    (_post([{"exercise": "a", "status": "owned", "points": 0, "max_points": 5}]), "status"),
    (_post([{"exercise": "a", "status": "passed", "points": 1e400, "max_points": 5}]),
     "from 0 to 1000"),
    (_post([{"exercise": "a", "status": "passed", "points": True, "max_points": 5}]),
     "expected a number"),
    (_post([{"exercise": "a", "status": "passed", "points": 1, "max_points": 5}] * 17),
     "a list of 1 to"),
])
def test_a_bad_post_is_refused(body, words):
    with pytest.raises(class_view.BadRecord, match=words):
        class_view.parse_records(body, "alice", 0.0)


def test_student_text_is_bounded_and_loses_its_control_characters():
    text = "\u202eevil\x1b[31m" + "x" * 500
    (record,) = class_view.parse_records(_post([{
        "exercise": "a", "status": "failed", "points": 0, "max_points": 5,
        "diagnosis": text}]), "alice", 0.0)
    assert len(record.diagnosis) <= class_view.MAX_TEXT
    assert not class_view.CONTROL.search(record.diagnosis)


def _record(student, exercise, status, diagnosis, at):
    return class_view.Record(student, exercise, status, 5.0 if status == "passed" else 0.0,
                             5.0, diagnosis, at)


def test_the_summary_counts_passes_tries_common_mistakes_and_who_is_stuck(tmp_path):
    now = 10_000.0
    state = class_view.ClassState(tmp_path)
    state.add([_record("s1", "activation_increment", "failed", "tau in ms", now - 900),
               _record("s1", "activation_increment", "failed", "tau in ms", now - 120),
               _record("s2", "activation_increment", "failed", "tau in ms", now - 60),
               _record("s2", "activation_increment", "failed", "tau in ms", now - 30),
               _record("s3", "activation_increment", "failed", "other", now - 30),
               _record("s3", "activation_increment", "passed", "", now - 10)])
    summary = state.summary(now)
    assert summary["exercises"] == [{"exercise": "activation_increment", "passed": 1,
                                     "regressed": 0, "trying": 2}]
    # s1's first "tau in ms" is older than the recent window, its second is not.
    recent = {row["diagnosis"]: row["students"] for row in summary["diagnoses"]}
    assert recent["tau in ms"] == 2 and recent["other"] == 1
    assert [row["student"] for row in summary["stuck"]] == ["s1"]
    assert summary["stuck"][0]["minutes"] == 15
    assert summary["students"][2]["exercises"] == {"activation_increment": "passed"}
    assert [row["last_check_minutes_ago"] for row in summary["students"]] == [2, 0, 0]
    # Kept on disk, mode 0600, and read back after a restart.
    assert (tmp_path / "records.jsonl").stat().st_mode & 0o777 == 0o600
    assert class_view.ClassState(tmp_path).summary(now) == summary


def test_a_real_session_who_left_who_never_started_and_who_broke_a_pass(tmp_path):
    """Issue 36, item 6: stuck counts only students still checking; the class list shows who
    has not started; a pass that fails again shows as regressed; a new session starts the
    page afresh and keeps the records."""
    roster = tmp_path / "students.txt"
    roster.write_text("# the class\nada\nbea\ncy\n")
    now = 100_000.0
    state = class_view.ClassState(tmp_path, roster)
    state.add([_record("ada", "muscle_torques", "failed", "wrong sign", now - 30 * 60),
               _record("ada", "muscle_torques", "failed", "wrong sign", now - 22 * 60),
               _record("bea", "muscle_torques", "passed", "", now - 20 * 60),
               _record("bea", "muscle_torques", "failed", "summed", now - 15 * 60),
               _record("bea", "muscle_torques", "failed", "summed", now - 60)])
    summary = state.summary(now)
    # ada has not checked for 22 minutes: not stuck; bea broke her pass 15 minutes ago.
    assert [(row["student"], row["minutes"]) for row in summary["stuck"]] == [("bea", 15)]
    assert summary["exercises"] == [{"exercise": "muscle_torques", "passed": 0,
                                     "regressed": 1, "trying": 1}]
    assert {row["student"]: row["exercises"] for row in summary["students"]} == {
        "ada": {"muscle_torques": "failed"}, "bea": {"muscle_torques": "regressed"},
        "cy": {}}
    assert summary["not_started"] == ["cy"]
    assert [row["last_check_minutes_ago"] for row in summary["students"]] == [22, 1, None]
    # A new session: nothing shown, everything kept, the start read back after a restart.
    state.new_session(now)
    fresh = state.summary(now + 60)
    assert fresh["records"] == 0 and fresh["exercises"] == [] and fresh["stuck"] == []
    assert fresh["not_started"] == ["ada", "bea", "cy"]
    assert len((tmp_path / "records.jsonl").read_text().splitlines()) == 5
    assert (tmp_path / "session.json").stat().st_mode & 0o777 == 0o600
    restarted = class_view.ClassState(tmp_path, roster)
    restarted.add([_record("cy", "muscle_torques", "passed", "", now + 90)])
    assert restarted.summary(now + 120)["not_started"] == ["ada", "bea"]


# --- the kernel's side: check() reports, in the background ------------------------------------

class _Collector(http.server.BaseHTTPRequestHandler):
    received: list = []
    delay_s = 0.0

    def do_POST(self):  # noqa: N802 (http.server's name)
        time.sleep(self.delay_s)
        length = int(self.headers["Content-Length"])
        type(self).received.append((self.headers.get("Authorization"),
                                    json.loads(self.rfile.read(length))))
        self.send_response(204)
        self.end_headers()

    def log_message(self, *args):
        pass


@pytest.fixture
def collector():
    _Collector.received, _Collector.delay_s = [], 0.0
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Collector)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05},
                              daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/records", _Collector
    server.shutdown()


def test_nothing_is_recorded_or_spent_without_the_hubs_variables(monkeypatch):
    from workshop_lib.checks import class_record

    monkeypatch.delenv(class_record.CLASS_VIEW_URL_ENV_VAR, raising=False)
    assert class_record.report_checks([object()]) is None


def test_check_reports_its_outcome_with_the_token_and_never_the_code(monkeypatch, collector,
                                                                      dataset):
    from workshop_lib.checks import class_record
    from workshop_lib.checks.report import check

    url, server = collector
    monkeypatch.setenv(class_record.CLASS_VIEW_URL_ENV_VAR, url)
    monkeypatch.setenv(class_record.TOKEN_ENV_VAR, "secret-token")
    started = []
    original = class_record.report_checks

    def remember(results):
        thread = original(results)
        started.append(thread)
        return thread

    monkeypatch.setattr("workshop_lib.checks.report.report_checks", remember)
    check("activation_increment", functions="solution", dataset=dataset)
    started[0].join(5)
    (authorization, records), = server.received
    assert authorization == "token secret-token"
    assert records == [{"exercise": "activation_increment", "status": "passed",
                        "points": 5.0, "max_points": 5.0, "diagnosis": ""}]


def test_a_slow_or_dead_service_never_delays_the_check(monkeypatch, collector):
    from workshop_lib.checks import class_record
    from workshop_lib.checks.outcome import CheckResult

    url, server = collector
    # The service answers later than the reporter waits (its timeout shortened for the test).
    monkeypatch.setattr(class_record, "REPORT_TIMEOUT_S", 0.3)
    server.delay_s = 1.0
    result = CheckResult("muscle_torques.hand_cases", "muscle_torques", False, 0.0, 2.0,
                         "summed over muscles: expected 0.25, got 1.75", "per muscle")
    monkeypatch.setenv(class_record.TOKEN_ENV_VAR, "t")
    for target in (url, "http://127.0.0.1:9/records"):      # slow, then nothing listening
        monkeypatch.setenv(class_record.CLASS_VIEW_URL_ENV_VAR, target)
        started = time.perf_counter()
        thread = class_record.report_checks([result])
        assert time.perf_counter() - started < 0.05
        thread.join(class_record.REPORT_TIMEOUT_S + 2)
        assert not thread.is_alive()            # one attempt, bounded
    assert class_record.records_of([result])[0]["diagnosis"] == "summed over muscles"


def test_the_diagnosis_sent_names_the_mistake_not_where_or_the_numbers(tmp_path, dataset):
    """τ typed in ms: the record says which τ is wrong, the same words for every student."""
    from workshop_lib.checks.class_record import records_of
    from workshop_lib.checks.report import check

    solution = (ROOT / "solutions" / "exercises.py").read_text(encoding="utf-8")
    wrong = tmp_path / "exercises.py"
    wrong.write_text(solution.replace("0.010", "10.0").replace("0.040", "40.0"),
                     encoding="utf-8")
    (record,) = records_of(check("activation_increment", functions=str(wrong),
                                 dataset=dataset).results)
    assert record["status"] == "failed" and record["points"] < record["max_points"]
    assert "tau" in record["diagnosis"] and "wrong" in record["diagnosis"]
    assert not any(character.isdigit() for character in record["diagnosis"])
