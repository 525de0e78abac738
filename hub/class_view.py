"""The instructor's live view of the class: a JupyterHub service (README, "The class, live").

Every ``check()`` in a student's kernel on the hub posts its outcome here (exercise, status,
points, the diagnosis's short text; never the student's code), authenticated by the student's
own server token (``$JUPYTERHUB_API_TOKEN``). The page, for instructors only, shows per
exercise how many pass now, how many passed and fail again (regressed) and how many are
trying, the most common diagnoses of the last minutes, who has been failing for longer than
``STUCK_MINUTES`` while still checking, who on the class list has not started, and a row per
student; it polls ``api/summary`` every ``POLL_SECONDS``. A "new session" button starts the
page afresh (the records before it are kept on disk, not shown).

What it trusts (its trust boundary):

- *Identity* comes from the hub alone: a record's student is the owner of the token that
  posted it (``HubAuthenticated``), never a field of the body, so a student can write only
  their own records. Records are accepted with a token in the ``Authorization`` header only:
  a page on the hub's origin cannot make a classmate's browser post with its cookie.
- *Reading* needs the custom scope ``custom:class-view:read``, which the hub's config grants to
  the instructors (``admin_users``) alone; anyone else gets 403.
- *A record's contents* are data: bounded (``MAX_BODY_BYTES``, ``MAX_RECORDS_PER_POST``,
  ``MAX_TEXT``), checked field by field, control characters removed; the time is the
  service's own clock. The page renders every string with ``textContent`` (no HTML is built
  from student text).

Records are kept in memory and appended to ``records.jsonl`` (mode 0600) in
``$CLASS_VIEW_STATE_DIR``, read back at a restart, with the session's start
(``session.json``); the class list is ``$CLASS_VIEW_ROSTER`` (the hub's students file).
Run by the hub (``c.JupyterHub.services``, see ``hub/class_view_config.py``); needs only
JupyterHub's own packages (tornado).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from urllib.parse import urlparse

from jupyterhub.services.auth import (
    HubAuthenticated,
    HubOAuth,
    HubOAuthCallbackHandler,
    HubOAuthenticated,
)
from jupyterhub.utils import url_path_join
from tornado import web
from tornado.httpserver import HTTPServer
from tornado.ioloop import IOLoop

#: The service's name in the hub (its URL is /services/<name>/).
SERVICE_NAME = "class-view"
#: The scope that lets a user read the page and the summary (instructors).
READ_SCOPE = "custom:class-view:read"
#: Bounds on what one post may carry.
MAX_BODY_BYTES = 16_384
MAX_RECORDS_PER_POST = 16
MAX_TEXT = 160
#: Statuses a check can have (workshop_lib.checks.outcome.CheckStatus).
STATUSES = ("passed", "failed", "not_implemented", "skipped", "unavailable")
#: Exercise names: the workbook's function names.
EXERCISE_PATTERN = re.compile(r"[a-z][a-z0-9_]{0,47}")
#: Who counts as stuck: failing for longer than this (minutes) ...
STUCK_MINUTES = 10.0
#: ... and still at it: a check in the last ACTIVE_MINUTES (minutes).
ACTIVE_MINUTES = 10.0
#: The diagnoses counted as "recent": the last RECENT_MINUTES.
RECENT_MINUTES = 10.0
#: How often the page asks for a new summary (s).
POLL_SECONDS = 2.0
#: Controls removed from student text (C0, DEL, C1, and the bidirectional overrides).
CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


#: Seconds the service keeps the hub's word on a token or a login (JupyterHub's default is
#: 300): a stopped server's token, a logged-out instructor, are refused within this.
AUTH_CACHE_S = 5


class _HubAuth:
    """Every handler's authentication by the hub: the application's one HubOAuth (tokens and
    instructors' logins), made by :func:`make_app` with :data:`AUTH_CACHE_S`, instead of
    JupyterHub's process-wide instance with its five-minute cache."""

    @property
    def hub_auth(self):
        return self.settings["hub_auth"]


class BadRecord(ValueError):
    """A post that is not a list of records as :func:`parse_records` expects."""


@dataclass(frozen=True)
class Record:
    """One check's outcome, as the service keeps it."""

    student: str
    exercise: str
    status: str
    points: float
    max_points: float
    diagnosis: str
    time: float                     # s since the epoch, the service's clock


def _text(value: object, field: str) -> str:
    if not isinstance(value, str):
        raise BadRecord(f"{field}: expected a string")
    return CONTROL.sub(" ", value)[:MAX_TEXT].strip()


def _number(value: object, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadRecord(f"{field}: expected a number")
    number = float(value)
    if not math.isfinite(number) or not 0 <= number <= 1000:
        raise BadRecord(f"{field}: expected a number from 0 to 1000")
    return number


def parse_records(body: bytes, student: str, now: float) -> list[Record]:
    """The records of one post by ``student`` (the token's owner), or BadRecord."""
    if len(body) > MAX_BODY_BYTES:
        raise BadRecord(f"body over {MAX_BODY_BYTES} bytes")
    try:
        items = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise BadRecord("body: expected JSON") from None
    if not isinstance(items, list) or not 1 <= len(items) <= MAX_RECORDS_PER_POST:
        raise BadRecord(f"body: expected a list of 1 to {MAX_RECORDS_PER_POST} records")
    records = []
    for item in items:
        if not isinstance(item, dict):
            raise BadRecord("record: expected an object")
        exercise = _text(item.get("exercise"), "exercise")
        if not EXERCISE_PATTERN.fullmatch(exercise):
            raise BadRecord("exercise: expected a function name")
        status = _text(item.get("status"), "status")
        if status not in STATUSES:
            raise BadRecord(f"status: expected one of {', '.join(STATUSES)}")
        records.append(Record(student, exercise, status,
                              _number(item.get("points"), "points"),
                              _number(item.get("max_points"), "max_points"),
                              _text(item.get("diagnosis", ""), "diagnosis"), now))
    return records


def read_roster(path: Path | None) -> list[str]:
    """The class list: one user name a line (``#`` comments), as hub/add_students.sh writes
    it; [] without one or when it cannot be read (the page then lists who checked)."""
    if path is None:
        return []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return []
    return sorted({line.strip() for line in lines if line.strip() and not line.startswith("#")})


def _ago_minutes(seconds: float) -> int:
    return int(max(seconds, 0) // 60)


class ClassState:
    """Every record of the class, the session the page shows, and its summary.

    A session starts when an instructor says so (``POST api/session``): the records before
    it are kept (``records.jsonl``) and no longer shown, so next week's class starts empty.
    """

    def __init__(self, state_dir: Path | None = None, roster: Path | None = None):
        self.records: list[Record] = []
        self.roster = roster
        self.path = None if state_dir is None else Path(state_dir) / "records.jsonl"
        self.session_path = None if state_dir is None else Path(state_dir) / "session.json"
        self.session_start = 0.0
        if self.path is not None and self.path.is_file():
            for line in self.path.read_text(encoding="utf-8").splitlines():
                try:
                    self.records.append(Record(**json.loads(line)))
                except (TypeError, ValueError):
                    continue                 # a torn last line after a crash
        if self.session_path is not None and self.session_path.is_file():
            try:
                self.session_start = float(json.loads(
                    self.session_path.read_text(encoding="utf-8"))["start"])
            except (KeyError, TypeError, ValueError):
                self.session_start = 0.0

    def add(self, records: list[Record]) -> None:
        self.records.extend(records)
        if self.path is not None:
            descriptor = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
            with os.fdopen(descriptor, "a", encoding="utf-8") as handle:
                for record in records:
                    handle.write(json.dumps(asdict(record)) + "\n")

    def new_session(self, now: float) -> None:
        """Show only what is checked from ``now`` on (earlier records stay on disk)."""
        self.session_start = now
        if self.session_path is not None:
            partial = self.session_path.with_suffix(".partial")
            descriptor = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
                json.dump({"start": now}, handle)
            os.replace(partial, self.session_path)

    def summary(self, now: float) -> dict:
        """What the page shows, as plain JSON: this session's records only."""
        records = [record for record in self.records if record.time >= self.session_start]
        latest: dict[tuple[str, str], Record] = {}
        passed_once: set[tuple[str, str]] = set()
        # Since when each (student, exercise) has been failing: its first try, or the first
        # failure after its latest pass.
        failing_since: dict[tuple[str, str], float] = {}
        last: dict[str, float] = {}
        recent: dict[tuple[str, str], set[str]] = {}
        for record in records:
            key = (record.student, record.exercise)
            latest[key] = record
            last[record.student] = max(last.get(record.student, 0.0), record.time)
            if record.status == "passed":
                passed_once.add(key)
                failing_since.pop(key, None)
            else:
                failing_since.setdefault(key, record.time)
                if record.diagnosis and now - record.time <= RECENT_MINUTES * 60:
                    recent.setdefault((record.exercise, record.diagnosis), set()).add(
                        record.student)

        def state(key: tuple[str, str]) -> str:
            if latest[key].status == "passed":
                return "passed"
            return "regressed" if key in passed_once else latest[key].status

        per_exercise = []
        for exercise in sorted({exercise for _, exercise in latest}):
            states = [state(key) for key in latest if key[1] == exercise]
            per_exercise.append({"exercise": exercise, "passed": states.count("passed"),
                                 "regressed": states.count("regressed"),
                                 "trying": len(states) - states.count("passed")
                                 - states.count("regressed")})
        counts = Counter({key: len(who) for key, who in recent.items()})
        diagnoses = [{"exercise": exercise, "diagnosis": diagnosis, "students": count}
                     for (exercise, diagnosis), count in counts.most_common(10)]
        # Stuck: failing for longer than STUCK_MINUTES and still at it (a check in the last
        # ACTIVE_MINUTES): a student who left is not stuck.
        stuck = sorted(
            ({"student": s, "exercise": e, "minutes": _ago_minutes(now - since),
              "diagnosis": latest[(s, e)].diagnosis}
             for (s, e), since in failing_since.items()
             if now - since > STUCK_MINUTES * 60 and now - last[s] <= ACTIVE_MINUTES * 60),
            key=lambda row: -row["minutes"])
        roster = read_roster(self.roster)
        students = [{"student": s,
                     "last_check_minutes_ago": _ago_minutes(now - last[s]) if s in last
                     else None,
                     "exercises": {e: state((who, e)) for (who, e) in latest if who == s}}
                    for s in sorted(set(roster) | set(last))]
        return {"exercises": per_exercise, "diagnoses": diagnoses, "stuck": stuck,
                "students": students, "not_started": [s for s in roster if s not in last],
                "records": len(records), "session_start": self.session_start,
                "stuck_minutes": STUCK_MINUTES, "recent_minutes": RECENT_MINUTES,
                "active_minutes": ACTIVE_MINUTES}


class RecordsHandler(_HubAuth, HubAuthenticated, web.RequestHandler):
    """POST api/records: a student's kernel reports its checks (token only)."""

    def check_xsrf_cookie(self):
        """Token-authenticated only: a post without the header is refused in :meth:`post`."""

    @web.authenticated
    def post(self):
        if not self.request.headers.get("Authorization", "").startswith("token "):
            raise web.HTTPError(403, "records are posted with the server's token")
        try:
            records = parse_records(self.request.body, self.current_user["name"], time.time())
        except BadRecord as error:
            raise web.HTTPError(400, str(error)) from None
        self.settings["state"].add(records)
        self.set_status(204)


class SummaryHandler(_HubAuth, HubOAuthenticated, web.RequestHandler):
    """GET api/summary: the class now (instructors only)."""

    hub_scopes = [READ_SCOPE]

    @web.authenticated
    def get(self):
        self.set_header("Cache-Control", "no-store")
        self.write(self.settings["state"].summary(time.time()))


class SessionHandler(_HubAuth, HubOAuthenticated, web.RequestHandler):
    """POST api/session: a new session starts now (instructors only; the page's button)."""

    hub_scopes = [READ_SCOPE]

    @web.authenticated
    def post(self):
        self.settings["state"].new_session(time.time())
        self.set_status(204)


class PageHandler(_HubAuth, HubOAuthenticated, web.RequestHandler):
    """GET /: the page (instructors only)."""

    hub_scopes = [READ_SCOPE]

    @web.authenticated
    def get(self):
        self.set_header("Cache-Control", "no-store")
        self.set_header("Content-Security-Policy",
                        "default-src 'self'; script-src 'self' 'unsafe-inline'; "
                        "style-src 'self' 'unsafe-inline'")
        # The page's fetches are cookie-authenticated, so JupyterHub's HubOAuth wants its
        # xsrf token with each (a fetch is not a navigation): handed to the page here.
        token = self.xsrf_token
        token = token.decode() if isinstance(token, bytes) else token
        page = (Path(__file__).with_name("class_view.html").read_text(encoding="utf-8")
                .replace("{{POLL_MS}}", str(int(POLL_SECONDS * 1000)))
                .replace("{{XSRF_JSON}}", json.dumps(token)))
        self.write(page)


class OAuthCallbackHandler(_HubAuth, HubOAuthCallbackHandler):
    """The end of an instructor's OAuth login, with the application's HubOAuth."""


def make_app(prefix: str, state: ClassState) -> web.Application:
    return web.Application(
        [(prefix, PageHandler),
         (url_path_join(prefix, "api/summary"), SummaryHandler),
         (url_path_join(prefix, "api/records"), RecordsHandler),
         (url_path_join(prefix, "api/session"), SessionHandler),
         (url_path_join(prefix, "oauth_callback"), OAuthCallbackHandler)],
        cookie_secret=os.urandom(32), xsrf_cookies=True, state=state,
        hub_auth=HubOAuth(cache_max_age=AUTH_CACHE_S))


def main() -> None:
    prefix = os.environ.get("JUPYTERHUB_SERVICE_PREFIX", f"/services/{SERVICE_NAME}/")
    state_dir = os.environ.get("CLASS_VIEW_STATE_DIR")
    if state_dir:
        Path(state_dir).mkdir(mode=0o700, parents=True, exist_ok=True)
    roster = os.environ.get("CLASS_VIEW_ROSTER")
    app = make_app(prefix, ClassState(Path(state_dir) if state_dir else None,
                                      Path(roster) if roster else None))
    url = urlparse(os.environ["JUPYTERHUB_SERVICE_URL"])
    HTTPServer(app, xheaders=True).listen(url.port, url.hostname)
    IOLoop.current().start()


if __name__ == "__main__":
    main()
