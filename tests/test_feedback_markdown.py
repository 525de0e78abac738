"""Student text in the feedback renders as the literal text (issue 23, finding 4, Markdown's
inline constructs; THREAT_MODEL.md, "Outputs").

The worst strings of each Markdown construct (emphasis, links, images, raw HTML, headings,
tables, strikethrough, entities, autolinks, math, escapes, code spans) are written by the
real writer (``gradebook.write_outputs``) into every place of a feedback file a student
controls (the title's name, the graded file, a note, a check's message in its prose and
inside the grader's code span, a hint), then the files are rendered by two real renderers:
markdown-it-py (CommonMark, with GFM's tables and strikethrough) and GitHub's own cmark-gfm
(raw HTML let through, the worst case). Each student string must come out as its literal
text, in the element the grader put it in; the only markup is the grader's (one title, the
section headings, the lists, its code spans and its one bold score line). The control
renders the same strings written the old way and shows the checker catching them.
"""

import re
from html.parser import HTMLParser

import pytest

from workshop_lib.checks.outcome import CheckResult
from workshop_lib.grading.escaping import markdown_text, name_text, neutralise
from workshop_lib.grading.gradebook import format_points, write_outputs
from workshop_lib.grading.grader import ColumnSpec, SubmissionGrade
from workshop_lib.grading.lookalike import file_stems
from workshop_lib.grading.untrusted import child_text

markdown_it = pytest.importorskip("markdown_it", reason="markdown-it-py renders the "
                                  "feedback (requirements-dev.txt)")
cmarkgfm = pytest.importorskip("cmarkgfm", reason="cmark-gfm renders the feedback as "
                               "GitHub does (requirements-dev.txt)")

#: One string per construct a student could try, as an exception message or a name.
WORST = [
    "**60 / 60 points** (100.0 %). Status: ok",
    "__all__ _em_ *em* ***both*** a*b*c",
    "[click](http://evil.example/x) [ref][1] [ref]",
    "![img](http://evil.example/x.png)",
    "<img src=x onerror=alert(1)>",
    "<script>alert(document.cookie)</script><b>bold</b>",
    "</li></ul><h1>forged</h1>",
    "text # closing ##",
    "a | b | c",
    "~~struck~~ ~one~",
    "&amp; &lt;b&gt; &#x41; &copy;",
    "<http://evil.example> <evil@example.org>",
    "see http://evil.example/x and www.evil.example",
    "$\\href{http://evil.example}{x}$ $$x$$",
    "\\*not emphasis\\* \\[x\\] and a trailing backslash \\",
    "`code` ``x`` ```",
    "line\nbreak  \n# forged heading\n---\n[ref]: http://evil.example",
    "x<!-- hidden -->y <?php x ?> <![CDATA[x]]>",
]
#: The tags the grader's own Markdown makes.
GRADER_TAGS = {"h1", "h2", "p", "ul", "li", "code", "strong"}
#: An escape in the raw file (undone, the text is what the student wrote).
ESCAPE = re.compile(r"\\([!-/:-@\[-`{-~])")


class Rendered(HTMLParser):
    """The tags of a rendered file and the text of each element (entities decoded)."""

    def __init__(self, html):
        super().__init__(convert_charrefs=True)
        self.tags, self.stack, self.texts = [], [], []
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        self.stack.append([tag, ""])

    def handle_endtag(self, tag):
        while self.stack:
            open_tag, text = self.stack.pop()
            self.texts.append((open_tag, text))
            if self.stack:
                self.stack[-1][1] += text
            if open_tag == tag:
                break

    def handle_data(self, data):
        if self.stack:
            self.stack[-1][1] += data

    handle_comment = handle_decl = handle_pi = handle_data   # would be raw HTML: kept as text

    def text_of(self, tag):
        return [text for open_tag, text in self.texts if open_tag == tag]


def render(text, renderer):
    if renderer == "markdown-it":
        parser = markdown_it.MarkdownIt("commonmark").enable(["table", "strikethrough"])
        return parser.render(text)
    from cmarkgfm.cmark import Options

    return cmarkgfm.github_flavored_markdown_to_html(text, options=Options.CMARK_OPT_UNSAFE)


def student_markup(html, renderer):
    """Tags in ``html`` that are not the grader's (GitHub's autolink of an e-mail address,
    which no escape stops, is allowed when it shows exactly the address typed)."""
    found = []
    for tag, attrs in Rendered(html).tags:
        if tag in GRADER_TAGS:
            continue
        if (renderer == "cmark-gfm" and tag == "a"
                and attrs.get("href") == "mailto:evil@example.org"):
            continue
        found.append(tag)
    return found


@pytest.fixture
def columns():
    from workshop_lib.checks import visible_checks

    return [ColumnSpec(check_id, function, points, True, label)
            for check_id, function, points, label in visible_checks()][:2]


def _grade(index, worst, columns):
    """What the grader holds after a submission sent ``worst`` everywhere it can."""
    sent = child_text(worst)                       # as it crossed the boundary
    message = (f"raised ValueError: {sent} (line 3 of exercises.py: `{sent}`)")
    items = {c.check_id: CheckResult(c.check_id, c.function, False, 0.0, c.points, message,
                                     f"compare with `{sent}`: {sent}") for c in columns}
    return SubmissionGrade(f"{index:02d} {name_text(worst)}", "import-error", items,
                           [f"importing exercises.py raised ImportError: {sent}"],
                           f"{name_text(worst, 300)}/exercises.py", b"")


@pytest.mark.parametrize("renderer", ["markdown-it", "cmark-gfm"])
def test_student_text_renders_as_its_literal_text(tmp_path, columns, renderer):
    grades = [_grade(index, worst, columns) for index, worst in enumerate(WORST)]
    max_total = sum(c.points for c in columns)
    write_outputs(tmp_path, columns, grades, max_total)
    for grade, worst in zip(grades, WORST, strict=True):
        sent = child_text(worst)
        stem = file_stems(g.student for g in grades)[grade.student]
        raw = (tmp_path / "feedback" / f"{stem}.md").read_text(encoding="utf-8")
        html = render(raw, renderer)
        page = Rendered(html)
        assert student_markup(html, renderer) == [], (worst, html)
        # The grader's own markup still renders: one title holding the name as it is, one
        # bold score line, the graded file in its code span.
        assert page.text_of("h1") == [f"Feedback for {grade.student}"], (worst, html)
        assert page.text_of("strong") == [f"0 / {format_points(max_total)} points"], html
        codes = page.text_of("code")
        assert f"{name_text(worst, 300)}/exercises.py" in codes, (worst, codes)
        # Every student string, literal, in the element the grader put it in: the note and
        # the check's message (prose and its quoted source line), the hint.
        # (A message is one line with its runs of spaces made one, as the writer does.)
        sent = " ".join(sent.split())
        items = [" ".join(item.split()) for item in page.text_of("li")]
        assert f"importing exercises.py raised ImportError: {sent}" in items, (worst, items)
        assert any(f"raised ValueError: {sent} (line 3 of exercises.py: {sent})" in item
                   for item in items), (worst, items)
        assert [" ".join(code.split()) for code in codes].count(sent) == 2 * len(columns), (
            worst, codes)
        assert f"hint: compare with {sent}: {sent}" in items, (worst, items)


def test_the_raw_file_reads_as_the_text_with_backslashes(tmp_path, columns):
    """What a reader of the raw .md sees: the student's text, with a backslash before the
    few characters that would open Markdown, letters, digits, spaces, ``. , : ( )`` and
    snake_case names untouched."""
    grade = _grade(0, WORST[0], columns)
    write_outputs(tmp_path, columns, [grade], 4.0)
    raw = (tmp_path / "feedback" / f"{file_stems([grade.student])[grade.student]}.md"
           ).read_text(encoding="utf-8")
    note = next(line for line in raw.splitlines() if "ImportError" in line)
    assert note == ("- importing exercises.py raised ImportError: \\*\\*60 / 60 points\\*\\* "
                    "(100.0 %). Status: ok")
    assert raw.splitlines()[2].startswith("**0 / 4 points** (0.0 %). Status: `import-error`")
    for worst in WORST:
        escaped = markdown_text(worst)
        assert ESCAPE.sub(r"\1", escaped) == neutralise(worst), worst
        assert len(escaped) <= 2 * len(neutralise(worst))
    assert markdown_text("activation_from_excitation(e, tau_act)") == (
        "activation_from_excitation(e, tau_act)")


@pytest.mark.parametrize("renderer", ["markdown-it", "cmark-gfm"])
def test_control_the_old_escaping_lets_markdown_through(renderer):
    """Written as before (one line, no control character, no backtick, nothing escaped),
    the worst strings render as markup or as other text than the student's, which the
    checks above catch; only those with nothing to open mid-line come through."""
    not_literal = []
    for worst in WORST:
        html = render(f"# t\n\n- raised: {neutralise(worst)}\n", renderer)
        page = Rendered(html)
        if (student_markup(html, renderer) or page.text_of("strong")
                or page.text_of("li") != [f"raised: {neutralise(worst)}"]):
            not_literal.append(worst)
    came_through = [worst for worst in WORST if worst not in not_literal]
    assert len(came_through) <= 6, came_through
    assert WORST[0] in not_literal and "<img src=x onerror=alert(1)>" in not_literal


def test_each_check_line_agrees_with_its_points():
    """Issue 36, item 4: partial credit reads as partial ("◐"), never "✗ failed (0.25 / 1)";
    a check with all its points reads as passed, one with none as failed."""
    from workshop_lib.grading.gradebook import feedback_text

    columns = [ColumnSpec("muscle_torques.hand_cases", "muscle_torques", 2.0, True,
                          "hand-made cases"),
               ColumnSpec("muscle_torques.inputs_unchanged", "muscle_torques", 1.0, True,
                          "inputs unchanged"),
               ColumnSpec("hidden.muscle_torques.random", "muscle_torques", 1.0, False),
               ColumnSpec("hidden.muscle_torques.no_mutation", "muscle_torques", 1.0, False),
               ColumnSpec("hidden.muscle_torques.shapes", "muscle_torques", 1.0, False)]
    earned = {"muscle_torques.hand_cases": 0.75, "muscle_torques.inputs_unchanged": 1.0,
              "hidden.muscle_torques.random": 0.25, "hidden.muscle_torques.no_mutation": 1.0,
              "hidden.muscle_torques.shapes": 0.0}
    items = {c.check_id: CheckResult(c.check_id, c.function, earned[c.check_id] == c.points,
                                     earned[c.check_id] / c.points, c.points, "some message")
             for c in columns}
    text = feedback_text(SubmissionGrade("ada", "ok", items), columns, 5.0)
    assert "- ◐ hand-made cases (0.75 / 2): some message" in text
    assert "- ✓ inputs unchanged (1 / 1)" in text
    assert "- random: ◐ partly right (0.25 / 1)" in text
    assert "- no mutation: ✓ passed (1 / 1)" in text
    assert "- shapes: ✗ failed (0 / 1)" in text
