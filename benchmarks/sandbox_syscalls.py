"""Which system calls a graded sandbox makes: the measurement behind the seccomp allowlist.

Grades a small class (a correct submission, the untouched stubs, a wrong one) with the real
``python -m workshop_lib grade`` under ``strace -f`` (as root: each sandbox as its own uid,
the inspection children included), then, in every traced process, keeps the calls made
after the sandbox's seccomp filter was loaded (bubblewrap's ``seccomp(SECCOMP_SET_MODE_FILTER,
...)`` or ``prctl(PR_SET_SECCOMP, ...)``) and in every process such a process started. It
prints each call with its count and, for the calls whose arguments the filter checks, the
values seen (``--keep`` keeps the traces); and the calls made that the allowlist
(``workshop_lib/grading/seccomp_filter.py``) does not allow, which must be none (exit
status 1 otherwise; the start-up probe's flock, refused on purpose, aside).

    python benchmarks/sandbox_syscalls.py [--keep DIR]
"""

from __future__ import annotations

import argparse
import collections
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

CALL = re.compile(r"^(?:\[pid\s+\d+\]\s+)?(?:<\.\.\. )?([a-z0-9_]+)\((.*)")
LOADED = re.compile(r"^(seccomp\(SECCOMP_SET_MODE_FILTER, 0, 0x|prctl\(PR_SET_SECCOMP, "
                    r"SECCOMP_MODE_FILTER).*\)\s+=\s+0$")
#: Calls made to be refused: the grader's start-up probe checks that flock is.
PROBED = {"flock"}
STARTED = re.compile(r"^(?:clone3?|fork|vfork)\(.*\)\s+=\s+(\d+)")


def make_class(folder: Path) -> None:
    solution = (REPO_ROOT / "solutions" / "exercises.py").read_text()
    stubs = (REPO_ROOT / "workshop_lib" / "exercises.py").read_text()
    wrong = solution.replace("TAU_ACTIVATION_S = 0.010", "TAU_ACTIVATION_S = 0.040")
    for name, source in (("correct", solution), ("stubs", stubs), ("wrong", wrong)):
        (folder / name).mkdir()
        (folder / name / "exercises.py").write_text(source)


def sandboxed_calls(traces: Path):
    """{call: count} and {call: Counter of first arguments} after a filter was loaded."""
    files = {int(p.suffix[1:]): p for p in traces.glob("trace.*")}
    # strace prints a clone's result as the pid in the caller's namespace: translated.

    filtered_pids: set[int] = set()
    counts: collections.Counter = collections.Counter()
    arguments: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    pending = sorted(files)
    # Each file once; a process started by a filtered one is filtered from its first call.
    done: set[int] = set()
    while pending:
        pid = pending.pop(0)
        if pid in done:
            continue
        done.add(pid)
        filtered = pid in filtered_pids
        for line in files[pid].read_text(errors="replace").splitlines():
            if not filtered:
                filtered = bool(LOADED.search(line))
                continue
            match = CALL.match(line)
            if not match or line.startswith("+++") or line.startswith("---"):
                continue
            name, rest = match.groups()
            counts[name] += 1
            arguments[name][rest.split(",")[:3].__str__()[:120]] += 1
            started = STARTED.match(line)
            if started and int(started.group(1)) in files:
                child = int(started.group(1))
                filtered_pids.add(child)
                done.discard(child)
                pending.append(child)
    return counts, arguments


def main() -> int:
    from workshop_lib.grading.seccomp_filter import allowed_calls

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", metavar="DIR", help="keep the traces in DIR")
    args = parser.parse_args()
    if shutil.which("strace") is None:
        sys.exit("sandbox_syscalls: needs strace (apt-get install strace)")
    temp = Path(tempfile.mkdtemp(prefix="sandbox-syscalls-"))
    try:
        submissions = temp / "submissions"
        submissions.mkdir()
        make_class(submissions)
        traces = Path(args.keep) if args.keep else temp / "traces"
        traces.mkdir(parents=True, exist_ok=True)
        result = subprocess.run(
            ["strace", "-f", "-ff", "-qq", "--pidns-translation", "-s", "64", "-o",
             str(traces / "trace"),
             sys.executable, "-m", "workshop_lib", "grade", str(submissions), "--out",
             str(temp / "graded"), "--jobs", "1", "--no-progress"],
            capture_output=True, text=True, check=False)
        if result.returncode != 0:
            sys.exit(f"sandbox_syscalls: grading failed: {result.stderr.strip()[-400:]}")
        print(result.stdout.strip())
        counts, arguments = sandboxed_calls(traces)
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    allowed = set(allowed_calls())
    print(f"{len(counts)} system calls made in the sandboxes:")
    for name, count in sorted(counts.items()):
        mark = "" if name in allowed else "   (the probe's: refused)" if name in PROBED \
            else "   <- NOT ALLOWED"
        print(f"  {name:24s} {count:7d}{mark}")
    for name in ("fcntl", "ioctl", "madvise", "prlimit64", "socket", "clone", "mmap",
                 "rt_sigaction", "prctl"):
        if name in arguments:
            print(f"  {name} arguments: {dict(arguments[name].most_common(12))}")
    missing = sorted(set(counts) - allowed - PROBED)
    if missing:
        print(f"made but not allowed: {', '.join(missing)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
