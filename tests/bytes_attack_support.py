"""The hostile submissions of issue 23's findings 3-6, as files a student could hand in, and
a way to measure what reading one costs a fresh process.

Used by tests/test_untrusted.py (the boundary on its own) and
tests/test_grading_attacks_bytes.py (the same attacks in a class, graded by the real CLI).
"""

import json
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
#: One long list: 2 MB of "1," (finding 3); the parser needs about 1 GB for it.
LONG_LIST = b"x = [" + b"1," * (1024 * 1024 - 8) + b"]\n"


def long_list_zip(path, copies=16):
    """A zip of ``copies`` exercises.py that are each one 2 MB list (68 kB for 16)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
        for index in range(copies):
            archive.writestr(f"copy{index:02d}/exercises.py", LONG_LIST)
    return path


def many_entries_zip(path, entries=600_000, claimed=None):
    """A zip whose central directory lists ``entries`` entries (zip64 end records, as a
    zip tool writes past 65 535 entries); ``claimed``: the count its end records state."""
    claimed = entries if claimed is None else claimed
    records = []
    for index in range(entries):
        name = b"e%07d/exercises.py" % index
        records.append(struct.pack("<4s4B4HL2L5H2L", b"PK\x01\x02", 20, 3, 20, 0, 0, 0, 0,
                                   0, 0, 0, 0, len(name), 0, 0, 0, 0, 0, 0) + name)
    directory = b"".join(records)
    offset = 0
    zip64_at = offset + len(directory)
    zip64 = struct.pack("<4sQ2H2L4Q", b"PK\x06\x06", 44, 45, 45, 0, 0, claimed, claimed,
                        len(directory), offset)
    locator = struct.pack("<4sLQL", b"PK\x06\x07", 0, zip64_at, 1)
    end = struct.pack("<4s4H2LH", b"PK\x05\x06", 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF,
                      0xFFFFFFFF, 0)
    Path(path).write_bytes(directory + zip64 + locator + end)
    return path


#: Runs one statement in a fresh interpreter and prints its peak memory and time.
_MEASURE = """
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
limit = int(sys.argv[3])
if limit:
    resource.setrlimit(resource.RLIMIT_AS, (limit << 20, limit << 20))
setup, statement = json.loads(sys.argv[2])
exec(setup)
def high_water_mb():
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over from the forking parent.
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
setup_peak_mb = high_water_mb()
started = time.monotonic()
error = ""
try:
    exec(statement)
except MemoryError:
    error = "MemoryError"
elapsed = time.monotonic() - started
print(json.dumps({"peak_mb": high_water_mb(),
                  "setup_peak_mb": setup_peak_mb,
                  "children_peak_mb":
                      resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
                  "seconds": elapsed, "error": error, "result": repr(globals().get("result"))}))
"""


def measure(setup, statement, memory_limit_mb=0, timeout=300):
    """{peak_mb, setup_peak_mb, children_peak_mb, seconds, error, result} of ``statement``
    run after ``setup`` in a fresh Python (peaks in MB: the process's after the statement
    and after the setup alone; ``result`` is the repr of a global named result, keep it
    short)."""
    done = subprocess.run([sys.executable, "-c", _MEASURE, str(REPO_ROOT),
                           json.dumps([setup, statement]), str(memory_limit_mb)],
                          capture_output=True, text=True, timeout=timeout, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])
