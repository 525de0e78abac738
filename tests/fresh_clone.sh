#!/usr/bin/env bash
# Proof from scratch: the README's two set-up commands work on a fresh clone with no data.
#
# Clones this repository's committed HEAD into a new temporary folder (whose parent has no
# shared/, so the tests cannot find ../shared/Input_data), makes a new virtual environment,
# runs the two commands of the README's first ```bash block under "## Set up and test",
# verbatim, without WORKSHOP_DATA, then runs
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

# The README's set-up commands, verbatim: the first ```bash block after "## Set up and test".
mapfile -t COMMANDS < <(awk '
    /^## Set up and test/ { section = 1; next }
    section && /^## /     { exit }
    section && /^```bash/ { inside = 1; next }
    inside && /^```/      { exit }
    inside && NF          { print }
' "$CLONE/README.md")
[ "${#COMMANDS[@]}" -eq 2 ] || fail "expected 2 commands in README.md's first bash block under '## Set up and test', found ${#COMMANDS[@]}: ${COMMANDS[*]:-none}"

step "new virtual environment with $("$PYTHON" --version 2>&1)"
"$PYTHON" -m venv "$WORK/venv"
# shellcheck disable=SC1091
source "$WORK/venv/bin/activate"

cd "$CLONE"
unset WORKSHOP_DATA
export WORKBOOK_FRESH_CLONE=1
for command in "${COMMANDS[@]}"; do
    step "README command: $command"
    bash -c "$command" || fail "README command failed: $command"
done

RUN_COMMAND="python -m workshop_lib run --model solution --out x.npz"
step "$RUN_COMMAND"
OUTPUT="$($RUN_COMMAND 2>&1)" || { echo "$OUTPUT"; fail "$RUN_COMMAND"; }
echo "$OUTPUT"
grep -qF "$DEMO_LINE" <<<"$OUTPUT" || fail "run did not say it used the demo subject"
[ -s x.npz ] || fail "run wrote no x.npz"
step "passed: the README's commands and run work on a clone with no data"
