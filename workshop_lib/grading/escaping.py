"""The one escaping function for every string a student controls that reaches a file or a
terminal the instructor reads (see THREAT_MODEL.md, "Bytes and names").

A student controls their submission's file and folder names, its zip entry names, its
source, what its process prints and the texts of its exceptions. :func:`neutralise` makes
any of them plain, printable text: bytes that are not UTF-8 become backslash escapes
(``\\xff``), control and format characters (newlines, carriage returns, ANSI escapes,
bidirectional overrides) become backslash escapes too, backticks become ``'`` (so no
student text can open or close a Markdown code span), and the length is bounded. The
writers of Markdown (:func:`markdown_text`, which also backslash-escapes what could open a
Markdown construct outside a code span), CSV (:func:`csv_cell`) and logs (:func:`log_text`)
are this function with their format's settings; nothing else escapes.
"""

from __future__ import annotations

import re
import unicodedata

#: Longest student text kept in one Markdown line or CSV cell (characters).
MAX_LINE_CHARS = 500
#: Longest name (student, file, zip entry) kept, in characters: a student's name is also
#: the name of their feedback file, and 60 characters of at most 4 UTF-8 bytes each, with
#: the ellipsis and ".md", stay within a file name's 255 bytes.
MAX_NAME_CHARS = 60
#: What a truncated text ends with.
ELLIPSIS = "…"
#: First characters a spreadsheet reads as a formula (OWASP, "CSV Injection").
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
#: Unicode categories escaped: control, format (bidi overrides, zero-width), separators of
#: lines and paragraphs, surrogates and unassigned code points.
_ESCAPED_CATEGORIES = {"Cc", "Cf", "Zl", "Zp", "Cs", "Co", "Cn"}


def _escape_character(character):
    code = ord(character)
    if code < 0x100:
        return f"\\x{code:02x}"
    if code < 0x10000:
        return f"\\u{code:04x}"
    return f"\\U{code:08x}"


def _as_text(value):
    """str of ``value``: bytes and lone surrogates (os.listdir's undecodable bytes) as
    ``\\xNN`` escapes of the bytes that are not UTF-8."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value).decode("utf-8", "backslashreplace")
    text = str(value)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        text = text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    return text


def is_utf8_name(name):
    """True when the str ``name`` (as os.listdir gives it) is valid UTF-8 on disk."""
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def neutralise(value, max_chars=MAX_LINE_CHARS, one_line=True, backticks=True):
    """Student-controlled ``value`` (str or bytes) as printable text.

    Parameters
    ----------
    value : str, bytes or object
        The text (an object is taken as ``str(value)``).
    max_chars : int
        Longest result (characters) before the ellipsis; longer text is cut.
    one_line : bool
        True: newlines and tabs are escaped too (a Markdown line, a CSV cell, a name).
        False: ``\\n`` and ``\\t`` are kept (a log).
    backticks : bool
        True: every backtick becomes ``'``.

    Returns
    -------
    str
        Every character printable (or ``\\n``/``\\t`` when not ``one_line``); at most
        ``max_chars`` + 1 characters.
    """
    # Escaping only lengthens the text: nothing past its first max_chars + 1 characters is
    # kept, so a long log costs what is written, not what was printed.
    text = _as_text(value)[:max_chars + 1]
    kept = []
    length = 0
    for run, character in _PLAIN_RUN_THEN_CHARACTER.findall(text):
        # Plain printable ASCII (no backtick) stands for itself.
        if length + len(run) > max_chars:
            kept.append(run[:max_chars - length] + ELLIPSIS)
            return "".join(kept)
        kept.append(run)
        length += len(run)
        if not character:
            continue
        piece = _neutral_character(character, one_line, backticks)
        if length + len(piece) > max_chars:
            kept.append(ELLIPSIS)
            break
        kept.append(piece)
        length += len(piece)
    return "".join(kept)


#: A run of printable ASCII characters other than the backtick, then one other character
#: (or the end of the text): the characters :func:`_neutral_character` looks at one by one.
_PLAIN_RUN_THEN_CHARACTER = re.compile(r"([\x20-\x5f\x61-\x7e]*)([^\x20-\x5f\x61-\x7e]?)",
                                       re.DOTALL)


def _neutral_character(character, one_line, backticks):
    """One character that is not plain printable ASCII, as :func:`neutralise` writes it."""
    if character in "\n\t" and not one_line:
        return character
    if unicodedata.category(character) in _ESCAPED_CATEGORIES:
        return _escape_character(character)
    if character == "`" and backticks:
        return "'"
    return character


#: Where student text sits in a Markdown line (see :func:`markdown_text`).
MARKDOWN_PLACES = ("text", "code", "message")
#: What can open an inline construct in CommonMark or GitHub's Markdown when it is not
#: backslash-escaped, inside a line the grader starts: emphasis (``*``; ``_`` unless it is
#: between two letters or digits, where CommonMark never reads it as emphasis, so
#: ``snake_case`` names stay as written), links and images (``[ ]``; ``!`` and ``( )`` do
#: nothing without them), raw HTML and autolinks (``<`` before a letter, ``/``, ``!`` or
#: ``?``), entities (``&``), strikethrough (``~``), tables (``|``), headings' closing
#: ``#``s, math where a renderer has it (``$``: JupyterLab, many LMS), a backslash that
#: would escape the next character (or, at the end, break the line), and GFM's bare
#: autolinks (``scheme://``, ``www.``). ``>``, ``-``, ``+``, ``=`` and ``1.`` open blocks
#: only at the start of a line, where no student text is written. Backticks never reach
#: here outside the grader's own code spans.
_MARKDOWN_OPENERS = re.compile(r"[*\[\]&~|#$]|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])"
                               r"|<(?=[A-Za-z/!?])|\\(?=[!-/:-@\[-`{-~]|$)|:(?=//)"
                               r"|(?<=www)\.", re.IGNORECASE)


def _escape_markdown(text):
    return _MARKDOWN_OPENERS.sub(lambda match: "\\" + match.group(0), text)


def markdown_text(value, max_chars=MAX_LINE_CHARS, place="text"):
    """Student-controlled ``value`` for one line of a Markdown file, rendered as the literal
    text: one line, no control character, at most ``max_chars`` characters before escaping.

    Parameters
    ----------
    value : str, bytes or object
    max_chars : int
    place : {'text', 'code', 'message'}
        ``'text'``: student text in the prose (a name in the title): backticks become
        ``'`` and every character that could open an inline construct is backslash-escaped.
        ``'code'``: student text inside a code span the grader writes around it (``Graded
        file: `...` ``): backticks become ``'`` and nothing else changes (inside a code span
        a backslash is literal; without a backtick the span cannot be closed early).
        ``'message'``: a grader's message whose student parts crossed the boundary
        neutralised (:func:`.untrusted.child_text`: no backtick left in them): its
        backticks are its own code spans, kept as they are; the prose between them is
        escaped as for ``'text'`` (an unpaired last backtick is escaped too).

    Returns
    -------
    str
        What a reader of the raw ``.md`` file sees: the text as it was, with a backslash
        before each ``* [ ] & ~ | # $`` outside code spans, before a ``_`` that is not
        inside a word, a ``<`` that could start a tag, a backslash that precedes
        punctuation, the ``:`` of ``://`` and the ``.`` of ``www.``
        (e.g. ``\\*\\*60 / 60 points\\*\\*``, ``\\[click\\](http\\://evil)``,
        ``\\<img src=x onerror=alert(1)\\>``); letters, digits, spaces and the rest of
        the punctuation (``. , : ; ( ) - + = / ' " >``) and ``snake_case`` names as
        written, so it stays readable.
        Not stopped: GitHub's autolinks of e-mail addresses (``a@b.org`` still becomes a
        ``mailto:`` link, showing exactly the text typed) and renderers' "fuzzy" linking of
        bare domain names (markdown-it's ``linkify``), which no escape prevents.
    """
    if place not in MARKDOWN_PLACES:
        raise ValueError(f"place={place!r}: expected one of {MARKDOWN_PLACES}")
    text = neutralise(value, max_chars, one_line=True, backticks=place != "message")
    if place == "code":
        return text
    if place == "text":
        return _escape_markdown(text)
    pieces = text.split("`")
    # An odd number of backticks: the last one opens nothing, and what follows it is prose.
    rest = pieces.pop() if len(pieces) % 2 == 0 else None
    line = "`".join(piece if index % 2 else _escape_markdown(piece)
                    for index, piece in enumerate(pieces))
    return line if rest is None else line + "\\`" + _escape_markdown(rest)


def csv_cell(value, max_chars=MAX_LINE_CHARS):
    """A CSV cell: one line, printable, and prefixed with ``'`` when it starts like a
    formula (``= + - @``, tab, carriage return; OWASP's rule), so a spreadsheet shows it
    as text."""
    raw = _as_text(value)
    text = neutralise(raw, max_chars, one_line=True, backticks=False)
    if raw.startswith(FORMULA_STARTS) or text.startswith(FORMULA_STARTS):
        text = "'" + text
    return text


def log_text(value, max_chars):
    """What a submission printed, for the instructor's log: lines kept, every other
    control character (carriage returns, terminal escapes) escaped, bounded."""
    return neutralise(value, max_chars, one_line=False, backticks=False)


def name_text(value, max_chars=MAX_NAME_CHARS):
    """A file, folder or zip entry name as the outputs show it (one line, printable)."""
    return neutralise(value, max_chars, one_line=True, backticks=True)
