"""The one escaping function for every string a student controls that reaches a file or a
terminal the instructor reads (see THREAT_MODEL.md, "Bytes and names").

A student controls their submission's file and folder names, its zip entry names, its
source, what its process prints and the texts of its exceptions. :func:`neutralise` makes
any of them plain, printable text: bytes that are not UTF-8 become backslash escapes
(``\\xff``), control and format characters (newlines, carriage returns, ANSI escapes,
bidirectional overrides) become backslash escapes too, backticks become ``'`` (so no
student text can open or close a Markdown code span), and the length is bounded. The
writers of Markdown (:func:`markdown_text`), CSV (:func:`csv_cell`) and logs
(:func:`log_text`) are this function with their format's settings; nothing else escapes.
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


def markdown_text(value, max_chars=MAX_LINE_CHARS, backticks=True):
    """Student text inside one line of a Markdown file: one line, no control characters,
    no backtick, at most ``max_chars`` characters.

    ``backticks=False`` only for a grader's message whose student parts already crossed
    the boundary neutralised (:mod:`.untrusted`): its own code spans stay code spans.
    """
    return neutralise(value, max_chars, one_line=True, backticks=backticks)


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
