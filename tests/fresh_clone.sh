#!/usr/bin/env bash
# Proof from scratch: the README's set-up commands work on a fresh clone with no data.
#
# Clones this repository's committed HEAD into a new temporary folder (whose parent has no
# shared/, so the tests cannot find ../shared/Input_data), makes a new virtual environment,
# runs, verbatim and without WORKSHOP_DATA, the students' install (the first ```bash block
# under "## Set up and test"), checks it brought JupyterLab and the workbook but no test tool,
# then the tests' commands (the ```bash block under "### Tests"), then runs
#     python -m workshop_lib run --model solution --out x.npz
# and checks it ran on the synthetic demo subject and said so.
#
# WORKBOOK_FRESH_CLONE=1 is set for everything inside, so the clone's own test suite skips
# tests/test_fresh_clone.py instead of recursing. KEEP_FRESH_CLONE=1 keeps the folder.
# Usage: tests/fresh_clone.sh        (exit 0 on success; the failing step is named otherwise)
set -euo pipefail

REPO="$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)"
PYTHON="${PYTHON:-python3}"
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

step() { echo "fresh-clone: $*"; }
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
unset WORKSHOP_DATA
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
for command in "${TEST_COMMANDS[@]}"; do
    run_readme "$command"
done

RUN_COMMAND="python -m workshop_lib run --model solution --out x.npz"
step "$RUN_COMMAND"
OUTPUT="$($RUN_COMMAND 2>&1)" || { echo "$OUTPUT"; fail "$RUN_COMMAND"; }
echo "$OUTPUT"
grep -qF "$DEMO_LINE" <<<"$OUTPUT" || fail "run did not say it used the demo subject"
[ -s x.npz ] || fail "run wrote no x.npz"
# The JupyterLite build as the README writes it, in a virtual environment of its own: its
# install command alone must bring everything the build imports (it once lacked numpy).
mapfile -t LITE_COMMANDS < <(awk '
    /^## No install: the workbook in a browser/ { section = 1; next }
    section && /^## /     { exit }
    section && /^```bash/ { inside = 1; next }
    inside && /^```/      { exit }
    inside && NF          { print }
' README.md)
[ "${#LITE_COMMANDS[@]}" -eq 2 ] || fail "expected 2 commands in README.md's first bash block under '## No install', found ${#LITE_COMMANDS[@]}"
deactivate
step "new virtual environment for the JupyterLite build"
"$PYTHON" -m venv "$WORK/lite-venv"
# shellcheck disable=SC1091
source "$WORK/lite-venv/bin/activate"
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
step "passed: the README's commands and run work on a clone with no data"
