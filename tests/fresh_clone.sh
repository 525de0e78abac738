#!/usr/bin/env bash
# Proof from scratch: the workbook installs as the README says and runs with no data.
#
# Clones this repository's committed HEAD into a new temporary folder (whose parent has no
# shared/, so nothing can find ../shared/Input_data) and, without WORKSHOP_DATA:
#   1. makes a new virtual environment and runs the students' install verbatim (the first
#      ```bash block under "## Set up and test"); checks it brought JupyterLab and the
#      workbook but no test tool;
#   2. runs   python -m workshop_lib run --model solution --out x.npz   there and checks it
#      ran on the synthetic demo subject and said so;
#   3. adds the README's JupyterLite install (requirements-lite.txt, which includes the
#      students' requirements.txt: so this environment holds exactly what that command alone
#      brings) and builds the site without data;
#   4. runs the README's test command (the fast set, ```bash block under "### Tests") in the
#      clone with no data, with the test tools of $TEST_PYTHON (default python3: the caller's
#      environment, which holds requirements-dev.txt).
# What .ci/run already is (a fresh clone, the README's dev install, the whole suite with the
# data) is not repeated here. WORKBOOK_FRESH_CLONE=1 is set for everything inside, so the
# clone's tests skip tests/test_fresh_clone.py instead of recursing. KEEP_FRESH_CLONE=1 keeps
# the folder.
# Usage: tests/fresh_clone.sh        (exit 0 on success; the failing step is named otherwise)
set -euo pipefail

REPO="$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)"
PYTHON="${PYTHON:-python3}"
TEST_PYTHON="${TEST_PYTHON:-python3}"
DEMO_LINE="using the synthetic demo subject: put the workshop's files in Input_data/ to use real data"

WORK="$(mktemp -d "${TMPDIR:-/tmp}/fresh-clone.XXXXXX")"
cleanup() {
    if [ "${KEEP_FRESH_CLONE:-0}" = "1" ]; then
        echo "fresh-clone: kept $WORK"
    else
        rm -rf "$WORK"
    fi
}
trap cleanup EXIT

step() { echo "fresh-clone: $* (at ${SECONDS} s)"; }
fail() { echo "fresh-clone: FAILED: $*" >&2; exit 1; }

CLONE="$WORK/clone"
step "cloning $REPO (HEAD $(git -C "$REPO" rev-parse --short HEAD)) into $CLONE"
git clone --quiet "$REPO" "$CLONE"
[ ! -e "$WORK/shared" ] || fail "$WORK/shared exists: the clone would find data beside it"

# The README's commands, verbatim: the bash blocks of "## Set up and test", numbered, with
# the subsection each is in ("student" before "### Tests", "tests" after).
readme_block() {   # $1: student|tests -> the commands of that part's first bash block
    awk -v want="$1" '
        /^## Set up and test/   { section = 1; part = "student"; next }
        section && /^## /       { exit }
        section && /^### Tests/ { part = "tests"; taken = 0; next }
        section && /^```bash/   { inside = 1; next }
        inside && /^```/        { inside = 0; if (part == want) taken = 1; next }
        inside && NF && part == want && !taken { print }
    ' "$CLONE/README.md"
}
mapfile -t STUDENT_COMMANDS < <(readme_block student)
mapfile -t TEST_COMMANDS < <(readme_block tests)
[ "${STUDENT_COMMANDS[*]:-}" = "python -m pip install -r requirements.txt" ] \
    || fail "README.md's students' install (first bash block under '## Set up and test') is not the one command 'python -m pip install -r requirements.txt': ${STUDENT_COMMANDS[*]:-none}"
[ "${#TEST_COMMANDS[@]}" -eq 2 ] || fail "expected 2 commands in README.md's bash block under '### Tests', found ${#TEST_COMMANDS[@]}: ${TEST_COMMANDS[*]:-none}"

step "new virtual environment with $("$PYTHON" --version 2>&1)"
"$PYTHON" -m venv "$WORK/venv"
# shellcheck disable=SC1091
source "$WORK/venv/bin/activate"

cd "$CLONE"
# No data: neither the dataset nor the subject posed from it.
unset WORKSHOP_DATA WORKSHOP_POSED_DATA
export WORKBOOK_FRESH_CLONE=1
run_readme() {
    step "README command: $1"
    bash -c "$1" || fail "README command failed: $1"
}
run_readme "${STUDENT_COMMANDS[0]}"
python -c "import jupyterlab, ipykernel, ipywidgets, matplotlib, workshop_lib" \
    || fail "the students' install did not bring JupyterLab, matplotlib and the workbook"
for tool in pytest nbval playwright ruff; do
    if python -c "import $tool" 2>/dev/null; then
        fail "the students' install brought $tool, a test tool (it belongs in requirements-dev.txt)"
    fi
done
step "the students' install has JupyterLab and the workbook, and no test tool"

RUN_COMMAND="python -m workshop_lib run --model solution --out x.npz"
step "$RUN_COMMAND"
OUTPUT="$($RUN_COMMAND 2>&1)" || { echo "$OUTPUT"; fail "$RUN_COMMAND"; }
echo "$OUTPUT"
grep -qF "$DEMO_LINE" <<<"$OUTPUT" || fail "run did not say it used the demo subject"
[ -s x.npz ] || fail "run wrote no x.npz"
# The JupyterLite build as the README writes it: its install command alone must bring
# everything the build imports (it once lacked numpy).
mapfile -t LITE_COMMANDS < <(awk '
    /^## No install: the workbook in a browser/ { section = 1; next }
    section && /^## /     { exit }
    section && /^```bash/ { inside = 1; next }
    inside && /^```/      { exit }
    inside && NF          { print }
' README.md)
[ "${#LITE_COMMANDS[@]}" -eq 2 ] || fail "expected 2 commands in README.md's first bash block under '## No install', found ${#LITE_COMMANDS[@]}"
# requirements-lite.txt includes requirements.txt: added to the students' environment, it
# leaves exactly what it alone installs (checked: it still starts with -r requirements.txt).
grep -qx -- "-r requirements.txt" requirements-lite.txt \
    || fail "requirements-lite.txt no longer includes requirements.txt: give the JupyterLite build a virtual environment of its own here"
run_readme "${LITE_COMMANDS[0]}"
# The clone has no data (the demo subject goes in) and no pyodide/ folder of its own.
LITE_BUILD="${LITE_COMMANDS[1]/--data Input_data /}"
if [ -n "${WORKSHOP_PYODIDE:-}" ]; then
    LITE_BUILD="${LITE_BUILD/--pyodide pyodide/--pyodide $WORKSHOP_PYODIDE}"
    step "README command (paths of this machine): $LITE_BUILD"
    OUTPUT="$(bash -c "$LITE_BUILD" 2>&1)" || { echo "$OUTPUT"; fail "$LITE_BUILD"; }
    [ -f site/lab/index.html ] || fail "the JupyterLite build wrote no site/lab/index.html"
    step "the JupyterLite site was built from requirements-lite.txt alone"
else
    step "README command: $LITE_BUILD (no WORKSHOP_PYODIDE: it must stop at the missing Pyodide)"
    OUTPUT="$(bash -c "$LITE_BUILD" 2>&1)" && fail "built a site without a Pyodide folder"
    grep -q "Pyodide folder not found" <<<"$OUTPUT" \
        || { echo "$OUTPUT"; fail "the JupyterLite build did not get as far as its Pyodide folder"; }
fi
deactivate
# The README's test commands: its dev install is .ci/run's (run there verbatim), its test
# command runs here, on the clone with no data.
grep -qxF "${TEST_COMMANDS[0]}" .ci/run \
    || fail "README.md's test install '${TEST_COMMANDS[0]}' is not a line of .ci/run (which proves it)"
[ "${TEST_COMMANDS[1]}" = "python -m pytest" ] \
    || fail "README.md's test command is not 'python -m pytest': ${TEST_COMMANDS[1]}"
step "README command, with the test tools of $TEST_PYTHON: ${TEST_COMMANDS[1]}"
PYTHONPATH="$CLONE" "$TEST_PYTHON" -m pytest -p no:cacheprovider \
    || fail "README command failed on the clone with no data: ${TEST_COMMANDS[1]}"
step "passed: the README's commands and run work on a clone with no data"
