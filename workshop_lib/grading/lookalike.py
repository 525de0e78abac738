"""Students' names that a reader could take for one another.

A submission's identity is its raw entry name (what the folder lists; the gradebook's row, the
feedback's file, duplicate detection and the LMS export all key on it). What a reader sees is
derived from it (escaped, cut: :mod:`.escaping`) and never read back, so two raw names may
*look* alike: the same display text (escaped or cut to the same 60 characters, ``@amy``
beside ``'@amy`` in a CSV cell), the same NFKC case-folded form (``josé`` precomposed and
decomposed, ``Alice`` and ``alice`` on a case-insensitive file system), or the same
confusable skeleton of Unicode TR39 (``carol`` with a Cyrillic ``а``, ``bob`` and ``bob`` +
U+3164 HANGUL FILLER). :func:`lookalike_pairs` finds each such pair; both are graded, and
both are flagged in one line that shows each raw name with its code points
(:func:`spelled`).

The skeleton follows TR39's definition (NFD, Default_Ignorable_Code_Point removed, each
character replaced by its prototype in Unicode's confusables.txt, NFD again), with the
confusables data of the maintained ``confusable_homoglyphs`` package: its characters are
grouped by being confusable with one another (transitively), and each group's prototype is
its smallest code point, so two names whose characters are confusable map to one skeleton.
"""

from __future__ import annotations

import functools
import hashlib
import re
import unicodedata

from .escaping import csv_cell, name_text

#: Default_Ignorable_Code_Point (Unicode's DerivedCoreProperties.txt), which TR39's skeleton
#: removes: soft hyphen, combining grapheme joiner, zero-width and bidi controls, Hangul
#: fillers, variation selectors, tags...
DEFAULT_IGNORABLE = re.compile(
    "[\u00ad\u034f\u061c\u115f\u1160\u17b4\u17b5\u180b-\u180f\u200b-\u200f\u202a-\u202e"
    "\u2060-\u206f\u3164\ufe00-\ufe0f\ufeff\uffa0\ufff0-\ufff8\U0001bca0-\U0001bca3"
    "\U0001d173-\U0001d17a\U000e0000-\U000e0fff]")
#: A feedback file's stem is the name itself only when it is this plain.
PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,59}")
#: Hex digits of the raw name's digest that tell two look-alike file stems apart.
STEM_DIGEST = 8


@functools.lru_cache(maxsize=1)
def _prototypes() -> dict[str, str]:
    """{character: its group's prototype} from confusable_homoglyphs' data (union-find)."""
    from confusable_homoglyphs import confusables  # type: ignore[import-untyped]

    parent: dict[str, str] = {}

    def find(char: str) -> str:
        while parent.setdefault(char, char) != char:
            parent[char] = parent[parent[char]]
            char = parent[char]
        return char

    for char, entries in confusables.confusables_data.items():
        for entry in entries:
            other = DEFAULT_IGNORABLE.sub("", entry["c"])
            if len(char) == 1 and len(other) == 1:
                a, b = find(char), find(other)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    return {char: find(char) for char in parent}


def skeleton(name: str) -> str:
    """TR39's skeleton of ``name`` (see the module docstring)."""
    prototypes = _prototypes()
    text = DEFAULT_IGNORABLE.sub("", unicodedata.normalize("NFD", name))
    return unicodedata.normalize("NFD", "".join(prototypes.get(c, c) for c in text))


def folded(name: str) -> str:
    """NFKC, case-folded (what a case-insensitive, normalising reader or file system sees)."""
    return unicodedata.normalize("NFKC", unicodedata.normalize("NFKC", name).casefold())


def looks(name: str) -> dict[str, str]:
    """Every form of ``name`` a reader compares: {kind: form}."""
    return {"shown as": name_text(name), "gradebook cell": csv_cell(name, MAX_CELL),
            "NFKC form": folded(name), "confusable skeleton": skeleton(folded(name))}


#: A name's gradebook cell is never cut: 255 bytes, each escaped to at most 10 characters.
MAX_CELL = 4096


def lookalike_pairs(names) -> list[tuple[str, str, str]]:
    """(name, other, how they collide) for every pair of distinct raw names that look alike,
    each pair once, in sorted order."""
    seen: dict[tuple[str, str], list[str]] = {}
    pairs: dict[tuple[str, str], str] = {}
    for name in sorted(set(names)):
        for kind, form in looks(name).items():
            for other in seen.get((kind, form), []):
                pairs.setdefault((other, name), kind)
            seen.setdefault((kind, form), []).append(name)
    return [(a, b, kind) for (a, b), kind in sorted(pairs.items())]


def spelled(name: str) -> str:
    """``name`` unambiguously: its escaped text and every code point (U+0062 ...)."""
    points = " ".join(f"U+{ord(c):04X}" for c in name)
    return f"{name_text(name)!r} ({points})"


def lookalike_line(name: str, other: str, kind: str) -> str:
    """The one line that flags a pair to the instructor."""
    return (f"look-alike names (same {kind}): {spelled(name)} and {spelled(other)}: both "
            f"graded, each in its own row")


def file_stems(names) -> dict[str, str]:
    """{raw name: the stem of its feedback and log files}: the name itself when it is plain
    ASCII (``alice``) and no other name folds to it, else its display text (cut) and the
    first hex digits of its raw bytes' SHA-256, so two names never share a file, even on a
    case-insensitive file system."""
    names = sorted(set(names))
    plain = [n for n in names if PLAIN_NAME.fullmatch(n) and n.strip(".")]
    clashing = {n for n in plain if sum(folded(m) == folded(n) for m in plain) > 1}
    stems = {}
    for name in names:
        if name in plain and name not in clashing:
            stems[name] = name
            continue
        digest = hashlib.sha256(name.encode("utf-8", "surrogateescape")).hexdigest()
        stem = name_text(name).replace("/", "\\x2f")
        stem = stem if stem.strip(".") else stem.replace(".", "\\x2e")
        stems[name] = f"{stem}~{digest[:STEM_DIGEST]}"
    return stems
