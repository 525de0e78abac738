"""The strict schema of every message a submission's process sends the grader.

No ProtocolError message quotes the child's bytes (it may reach a note in the feedback);
every text the child sends (error messages, type names, refusals) is kept only as
:func:`.untrusted.child_text` makes it, and every int as :func:`.untrusted.reply_number`
makes it (a float, or the student's ``invalid-result``).

The child is the student's code: it may write anything to its pipes. :func:`read_reply`
reads one framed message and :func:`validate_reply` checks it completely (exact keys, types,
sizes, counts, array dtypes and shapes, every payload used exactly once) before the grader
uses any of it; anything else raises :class:`ProtocolError`, which gives that student the
status ``protocol-error`` and never stops the run. Nothing here calls a method of an object
built from the child's bytes other than the JSON decoder's plain dicts, lists, str, int,
float, bool and None.

Replies (``payload_sizes`` is always present, a list of byte counts)::

    {"ok": true,  "stage": "import"}
    {"ok": false, "stage": "import", "error": ERROR}
    {"ok": true,  "result": VALUE, "mutated": {"<argument index>": VALUE, ...}}
    {"ok": false, "error": ERROR}

    ERROR = {"type": identifier (<= 100 chars), "message": str (<= 2000 chars),
             "lineno": int >= 1 or null}
    VALUE = {"t": "none"} | {"t": "bool", "v": bool} | {"t": "float", "v": float}
          | {"t": "int", "v": decimal str (<= 400 chars)} | {"t": "other", "type": str}
          | {"t": "array", "dtype": "<f8" ..., "shape": [int, ...], "p": payload index,
             "scalar": bool}
"""

from __future__ import annotations

import json
import re
import struct

import numpy as np

# A returned object that is not numbers (e.g. a str) stands in as the runner's own
# UnusableResult on both sides of the pipe: never a pass.
from .runner import UnusableResult, split_payloads
from .untrusted import child_text, reply_number

#: Largest JSON header accepted from a child (bytes).
MAX_HEADER_BYTES = 64 * 1024
#: Largest payload of one reply (bytes): the result and the mutated inputs of a call on the
#: full dataset (8240 x 43 float64 is 2.8 MB) fit many times over.
MAX_PAYLOAD_BYTES = 64 * 1024 * 1024
#: Most payloads (arrays) in one reply: a result plus one per argument.
MAX_PAYLOADS = 16
#: Most elements of any array, and most dimensions.
MAX_ELEMENTS = 8 * 1024 * 1024
MAX_DIMENSIONS = 8
#: Array dtypes accepted: little-endian or byte-order-free numbers and booleans.
_DTYPES = {"<f8", "<f4", "<f2", "<i8", "<i4", "<i2", "|i1", "<u8", "<u4", "<u2", "|u1", "|b1"}
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]{0,99}$")
_INTEGER = re.compile(r"^-?[0-9]{1,400}$")
_FRAME = struct.Struct("<QQ")   # header length, number of payload bytes


class ProtocolError(ValueError):
    """A reply that does not follow the schema (one line, for the instructor's notes)."""


def read_reply(read_exactly):
    """Read one framed reply with ``read_exactly(n) -> bytearray``: (header dict, payloads).

    Raises ProtocolError for a frame too large, a header that is not a JSON object, or
    payload sizes that do not add up; the header is not validated further here.
    """
    head_size, payload_size = _FRAME.unpack(bytes(read_exactly(_FRAME.size)))
    if head_size > MAX_HEADER_BYTES:
        raise ProtocolError(f"reply header of {head_size} bytes (at most {MAX_HEADER_BYTES})")
    if payload_size > MAX_PAYLOAD_BYTES:
        raise ProtocolError(f"reply payload of {payload_size} bytes "
                            f"(at most {MAX_PAYLOAD_BYTES})")
    raw = read_exactly(head_size)
    try:
        # RecursionError (deep nesting), huge ints, bad UTF-8: all just "not the schema".
        header = json.loads(bytes(raw).decode("utf-8"))
    except Exception:                               # noqa: BLE001
        raise ProtocolError("reply header is not valid JSON") from None
    if not isinstance(header, dict):
        raise ProtocolError("reply header is not a JSON object")
    sizes = header.get("payload_sizes")
    if (not isinstance(sizes, list) or len(sizes) > MAX_PAYLOADS
            or not all(type(s) is int and s >= 0 for s in sizes) or sum(sizes) != payload_size):
        raise ProtocolError("reply payload sizes are missing or do not add up")
    return header, split_payloads(read_exactly(payload_size), sizes)


def _keys(obj, required, optional=(), what="reply"):
    if not isinstance(obj, dict):
        raise ProtocolError(f"{what} is not an object")
    keys = set(obj)
    missing = set(required) - keys
    extra = keys - set(required) - set(optional)
    if missing or extra:
        # Never quote the child's keys: a message may end up in a note.
        raise ProtocolError(f"{what} does not have exactly the keys {', '.join(sorted(required))}")


def validate_error(error):
    """The (type name, message, lineno) of a valid ERROR object."""
    _keys(error, ("type", "message", "lineno"), what="error")
    type_name, message, lineno = error["type"], error["message"], error["lineno"]
    if not isinstance(type_name, str) or not _IDENTIFIER.match(type_name):
        raise ProtocolError("error type is not an identifier")
    if not isinstance(message, str) or len(message) > 2000:
        raise ProtocolError("error message is not a string of at most 2000 characters")
    if lineno is not None and not (type(lineno) is int and 1 <= lineno <= 1_000_000):
        raise ProtocolError("error line number is not a positive integer")
    # The message reaches notes and feedback: it crosses here, neutralised once.
    return type_name, child_text(message), lineno


def decode_value(description, payloads, used):
    """The value a VALUE description stands for; ``used`` collects payload indices."""
    if not isinstance(description, dict):
        raise ProtocolError("value is not an object")
    kind = description.get("t")
    if kind == "none":
        _keys(description, ("t",), what="value")
        return None
    if kind == "bool":
        _keys(description, ("t", "v"), what="value")
        if type(description["v"]) is not bool:
            raise ProtocolError("bool value is not a bool")
        return description["v"]
    if kind == "float":
        _keys(description, ("t", "v"), what="value")
        if type(description["v"]) is not float:
            raise ProtocolError("float value is not a float")
        return description["v"]
    if kind == "int":
        _keys(description, ("t", "v"), what="value")
        if not isinstance(description["v"], str) or not _INTEGER.match(description["v"]):
            raise ProtocolError("int value is not a decimal string of at most 400 digits")
        return reply_number(int(description["v"]))
    if kind == "other":
        _keys(description, ("t", "type"), what="value")
        if not isinstance(description["type"], str) or len(description["type"]) > 200:
            raise ProtocolError("type name is not a short string")
        return UnusableResult(child_text(description["type"], 80))
    if kind == "array":
        _keys(description, ("t", "dtype", "shape", "p", "scalar"), what="array")
        dtype_text, shape, index = description["dtype"], description["shape"], description["p"]
        if not isinstance(dtype_text, str) or dtype_text not in _DTYPES:
            raise ProtocolError("array dtype is not a little-endian number or bool type")
        if (not isinstance(shape, list) or len(shape) > MAX_DIMENSIONS
                or not all(type(n) is int and 0 <= n <= MAX_ELEMENTS for n in shape)):
            raise ProtocolError("array shape is not a short list of sizes")
        count = 1
        for n in shape:
            count *= n
        if count > MAX_ELEMENTS:
            raise ProtocolError(f"array of {count} elements (at most {MAX_ELEMENTS})")
        if type(description["scalar"]) is not bool or (description["scalar"] and shape):
            raise ProtocolError("array scalar flag is not a bool (or a scalar has a shape)")
        if type(index) is not int or not 0 <= index < len(payloads) or index in used:
            raise ProtocolError("array payload index is invalid or used twice")
        used.add(index)
        dtype = np.dtype(dtype_text)
        buffer = payloads[index]
        if count * dtype.itemsize != len(buffer):
            raise ProtocolError("array size does not match its shape and dtype")
        # The buffer is a view of a bytearray read for this reply: a private, writable copy.
        array = np.frombuffer(buffer, dtype=dtype).reshape(shape)
        return array[()] if description["scalar"] else array
    raise ProtocolError("value of an unknown kind")


def validate_import_reply(header):
    """None when the import succeeded, else its (type name, message, lineno)."""
    if header.get("ok") is True:
        _keys(header, ("ok", "stage", "payload_sizes"))
    else:
        _keys(header, ("ok", "stage", "error", "payload_sizes"))
    if header["stage"] != "import" or type(header["ok"]) is not bool:
        raise ProtocolError("import reply has the wrong stage or ok flag")
    if header["payload_sizes"]:
        raise ProtocolError("import reply carries payloads")
    return None if header["ok"] else validate_error(header["error"])


def validate_call_reply(header, payloads, arg_count):
    """A call's reply: ("ok", result, {argument index: value}) or ("error", ERROR tuple).

    Every payload must be used exactly once; ``mutated`` may name only array arguments
    that exist (indices below ``arg_count``).
    """
    if type(header.get("ok")) is not bool:
        raise ProtocolError("reply has no ok flag")
    if not header["ok"]:
        _keys(header, ("ok", "error", "payload_sizes"))
        if header["payload_sizes"]:
            raise ProtocolError("error reply carries payloads")
        return "error", validate_error(header["error"])
    _keys(header, ("ok", "result", "mutated", "payload_sizes"))
    used: set[int] = set()
    result = decode_value(header["result"], payloads, used)
    mutated_in = header["mutated"]
    if not isinstance(mutated_in, dict) or len(mutated_in) > arg_count:
        raise ProtocolError("mutated is not an object of argument indices")
    mutated = {}
    for key, description in mutated_in.items():
        if not (isinstance(key, str) and key.isdigit() and int(key) < arg_count):
            raise ProtocolError("mutated names an argument that does not exist")
        value = decode_value(description, payloads, used)
        if not isinstance(value, np.ndarray):
            raise ProtocolError("mutated holds a value that is not an array")
        mutated[int(key)] = value
    if len(used) != len(payloads):
        raise ProtocolError("reply carries payloads no value uses")
    return "ok", (result, mutated)


def parse_refusals(data):
    """The refusals a child reported on its report pipe: lines of printable text.

    Returns the list of lines; raises ProtocolError for bytes that are not short lines of
    printable UTF-8 (the only thing the runner's guard writes there).
    """
    try:
        text = bytes(data).decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError("the refusal report is not UTF-8") from None
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    for line in lines:
        if not line or len(line) > 300 or not line.isprintable():
            raise ProtocolError("the refusal report is not short lines of printable text")
    return [child_text(line, 300) for line in lines]
