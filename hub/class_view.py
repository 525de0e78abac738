"""The instructor's live view of the class: a JupyterHub service (README, "The class, live").

Every ``check()`` in a student's kernel on the hub posts its outcome here (exercise, status,
points, the diagnosis's short text; never the student's code), authenticated by the student's
own server token (``$JUPYTERHUB_API_TOKEN``). The page, for instructors only, shows per
exercise how many have passed and how many are trying, the most common diagnoses of the last
minutes, who has tried without passing for longer than ``STUCK_MINUTES``, and a row per
student; it polls ``api/summary`` every ``POLL_SECONDS``.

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
``$CLASS_VIEW_STATE_DIR``, read back at a restart. Run by the hub
(``c.JupyterHub.services``, see ``hub/class_view_config.py``); needs only JupyterHub's own
packages (tornado).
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

from jupyterhub.services.auth import HubAuthenticated, HubOAuthCallbackHandler, HubOAuthenticated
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
#: Who counts as stuck: tried for longer than this without passing (minutes).
STUCK_MINUTES = 10.0
#: The diagnoses counted as "recent": the last RECENT_MINUTES.
RECENT_MINUTES = 10.0
#: How often the page asks for a new summary (s).
POLL_SECONDS = 2.0
#: Controls removed from student text (C0, DEL, C1, and the bidirectional overrides).
CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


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


class ClassState:
    """Every record of the class, and the summary the page shows."""

    def __init__(self, state_dir: Path | None = None):
        self.records: list[Record] = []
        self.path = None if state_dir is None else Path(state_dir) / "records.jsonl"
        if self.path is not None and self.path.is_file():
            for line in self.path.read_text(encoding="utf-8").splitlines():
                try:
                    self.records.append(Record(**json.loads(line)))
                except (TypeError, ValueError):
                    continue                 # a torn last line after a crash

    def add(self, records: list[Record]) -> None:
        self.records.extend(records)
        if self.path is not None:
            descriptor = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
            with os.fdopen(descriptor, "a", encoding="utf-8") as handle:
                for record in records:
                    handle.write(json.dumps(asdict(record)) + "\n")

    def summary(self, now: float) -> dict:
        """What the page shows, as plain JSON."""
        first_try: dict[tuple[str, str], float] = {}
        passed: dict[tuple[str, str], float] = {}
        last: dict[str, float] = {}
        latest: dict[tuple[str, str], Record] = {}
        recent: dict[tuple[str, str], set[str]] = {}
        for record in self.records:
            key = (record.student, record.exercise)
            first_try.setdefault(key, record.time)
            last[record.student] = max(last.get(record.student, 0.0), record.time)
            latest[key] = record
            if record.status == "passed":
                passed.setdefault(key, record.time)
            elif record.diagnosis and now - record.time <= RECENT_MINUTES * 60:
                recent.setdefault((record.exercise, record.diagnosis), set()).add(
                    record.student)
        exercises = sorted({exercise for _, exercise in first_try})
        per_exercise = []
        for exercise in exercises:
            students = [s for s, e in first_try if e == exercise]
            done = [s for s in students if (s, exercise) in passed]
            per_exercise.append({"exercise": exercise, "passed": len(done),
                                 "trying": len(students) - len(done)})
        counts = Counter({key: len(who) for key, who in recent.items()})
        diagnoses = [{"exercise": exercise, "diagnosis": diagnosis, "students": count}
                     for (exercise, diagnosis), count in counts.most_common(10)]
        stuck = sorted(
            ({"student": s, "exercise": e, "minutes": round((now - t) / 60, 1),
              "diagnosis": latest[(s, e)].diagnosis}
             for (s, e), t in first_try.items()
             if (s, e) not in passed and now - t > STUCK_MINUTES * 60),
            key=lambda row: -row["minutes"])
        students = [{"student": s, "last_check_s_ago": round(now - last[s]),
                     "exercises": {e: ("passed" if (s, e) in passed else latest[(s, e)].status)
                                   for (who, e) in first_try if who == s}}
                    for s in sorted(last)]
        return {"exercises": per_exercise, "diagnoses": diagnoses, "stuck": stuck,
                "students": students, "records": len(self.records),
                "stuck_minutes": STUCK_MINUTES, "recent_minutes": RECENT_MINUTES}


class RecordsHandler(HubAuthenticated, web.RequestHandler):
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


class SummaryHandler(HubOAuthenticated, web.RequestHandler):
    """GET api/summary: the class now (instructors only)."""

    hub_scopes = [READ_SCOPE]

    @web.authenticated
    def get(self):
        self.set_header("Cache-Control", "no-store")
        self.write(self.settings["state"].summary(time.time()))


class PageHandler(HubOAuthenticated, web.RequestHandler):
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


def make_app(prefix: str, state: ClassState) -> web.Application:
    return web.Application(
        [(prefix, PageHandler),
         (url_path_join(prefix, "api/summary"), SummaryHandler),
         (url_path_join(prefix, "api/records"), RecordsHandler),
         (url_path_join(prefix, "oauth_callback"), HubOAuthCallbackHandler)],
        cookie_secret=os.urandom(32), xsrf_cookies=True, state=state)


def main() -> None:
    prefix = os.environ.get("JUPYTERHUB_SERVICE_PREFIX", f"/services/{SERVICE_NAME}/")
    state_dir = os.environ.get("CLASS_VIEW_STATE_DIR")
    if state_dir:
        Path(state_dir).mkdir(mode=0o700, parents=True, exist_ok=True)
    app = make_app(prefix, ClassState(Path(state_dir) if state_dir else None))
    url = urlparse(os.environ["JUPYTERHUB_SERVICE_URL"])
    HTTPServer(app, xheaders=True).listen(url.port, url.hostname)
    IOLoop.current().start()


if __name__ == "__main__":
    main()
