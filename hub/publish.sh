#!/usr/bin/env bash
# Put a (new) student release in front of the class, as root:  hub/publish.sh RELEASE_DIR
# It installs the release non-editably into the shared environment (WORKBOOK_ENV), replaces
# WORKBOOK_CLASS_DIR/release (copied into new homes at their first spawn with
# WORKBOOK_HANDOUT=copy) and commits it to WORKBOOK_CLASS_DIR/workbook.git (what nbgitpuller
# links pull: a student's next click merges it into their copy and keeps their edits).
set -euo pipefail
[ "$(id -u)" = 0 ] || { echo "error: run hub/publish.sh as root (it installs into the shared environment)" >&2; exit 2; }
if [ $# -ne 1 ]; then
    echo "usage: hub/publish.sh RELEASE_DIR" >&2; exit 2
fi
RELEASE="$(cd "$1" && pwd)"
ENV="${WORKBOOK_ENV:-/opt/workbook-venv}"
CLASS="${WORKBOOK_CLASS_DIR:-/srv/workbook}"
[ -d "$RELEASE/workshop_lib" ] || { echo "error: $RELEASE is not a student release" >&2; exit 2; }
if [ -e "$RELEASE/solutions" ] || [ -e "$RELEASE/tests" ]; then
    echo "error: $RELEASE holds solutions/ or tests/: publish a release (python -m workshop_lib release)" >&2
    exit 2
fi
[ -x "$ENV/bin/python" ] || { echo "error: $ENV: no shared environment (run hub/install.sh)" >&2; exit 2; }
umask 022
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
# pip builds in the folder it installs from (build/, *.egg-info): a copy, never the release.
cp -R "$RELEASE" "$WORK/build-copy"
"$ENV/bin/python" -m pip install -q --no-deps --force-reinstall "$WORK/build-copy"
chmod -R a+rX "$ENV"
# The class cache (README, "The class cache"): the dataset parsed and the EMG filtered once,
# by the python and the release the kernels run (its key holds both), from / so that no
# workshop_lib of the current folder is imported instead of the installed one.
if [ -d "$CLASS/data" ]; then
    (cd / && env -u PYTHONPATH -u WORKSHOP_CACHE "$ENV/bin/python" -m workshop_lib class-cache --data "$CLASS/data")
fi
rm -rf "$CLASS/release.new"
cp -R "$RELEASE" "$CLASS/release.new"
chmod -R a+rX,go-w "$CLASS/release.new"
rm -rf "$CLASS/release.old"
[ -d "$CLASS/release" ] && mv "$CLASS/release" "$CLASS/release.old"
mv "$CLASS/release.new" "$CLASS/release"
rm -rf "$CLASS/release.old"

export GIT_CONFIG_GLOBAL="$CLASS/gitconfig" GIT_AUTHOR_NAME=instructor \
    GIT_AUTHOR_EMAIL=instructor@localhost GIT_COMMITTER_NAME=instructor \
    GIT_COMMITTER_EMAIL=instructor@localhost
[ -d "$CLASS/workbook.git" ] || git init -q --bare -b main "$CLASS/workbook.git"
git clone -q "$CLASS/workbook.git" "$WORK/workbook" 2>/dev/null
git -C "$WORK/workbook" checkout -q -B main
find "$WORK/workbook" -mindepth 1 -maxdepth 1 ! -name .git -exec rm -rf {} +
cp -R "$CLASS/release/." "$WORK/workbook/"
git -C "$WORK/workbook" add -A
if git -C "$WORK/workbook" diff --cached --quiet; then
    echo "published: $CLASS/release (workbook.git already holds it)"
else
    git -C "$WORK/workbook" commit -q -m "release $(date -u +%Y-%m-%dT%H:%MZ)"
    git -C "$WORK/workbook" push -q origin main
    echo "published: $CLASS/release and a new commit in $CLASS/workbook.git"
fi
chmod -R a+rX "$CLASS/workbook.git"
