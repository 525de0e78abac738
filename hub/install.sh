#!/usr/bin/env bash
# Install one class's hub on this machine (README, "Teaching a class on JupyterHub"). As root:
#   hub/install.sh RELEASE_DIR DATA_DIR
# RELEASE_DIR: a student release (python -m workshop_lib release --out RELEASE_DIR).
# DATA_DIR: the subject's nine files. Environment (defaults for a real class):
#   WORKBOOK_ENV=/opt/workbook-venv  the shared environment (outside every home)
#   WORKBOOK_CLASS_DIR=/srv/workbook the class: data, release, workbook.git, roster, state
set -euo pipefail
[ "$(id -u)" = 0 ] || { echo "error: run hub/install.sh as root (it installs into /opt and /srv)" >&2; exit 2; }
if [ $# -ne 2 ]; then
    echo "usage: hub/install.sh RELEASE_DIR DATA_DIR" >&2; exit 2
fi
HUB="$(cd "$(dirname "$0")" && pwd)"
RELEASE="$(cd "$1" && pwd)"
DATA="$(cd "$2" && pwd)"
ENV="${WORKBOOK_ENV:-/opt/workbook-venv}"
CLASS="${WORKBOOK_CLASS_DIR:-/srv/workbook}"
PYTHON="${WORKBOOK_PYTHON:-/usr/bin/python3}"   # a python every uid can run (not under /root)
[ -d "$RELEASE/workshop_lib" ] || { echo "error: $RELEASE is not a student release" >&2; exit 2; }
[ -d "$RELEASE/solutions" ] && { echo "error: $RELEASE holds solutions/: use the release" >&2; exit 2; }
umask 022

# 1. The shared environment: the release's requirements and the hub's (publish.sh, below,
#    installs the release itself, non-editably: nothing points back at an instructor's tree).
if [ ! -x "$ENV/bin/jupyterhub" ]; then
    "$PYTHON" -m venv "$ENV"
    "$ENV/bin/python" -m pip install -q --upgrade pip
fi
# The release's requirements, its local folders (./jupyterlab_settings: JupyterLab's, the
# server's and the kernels' settings for the workbook) named by their full path: pip reads a
# relative one from the caller's working folder, and the class got no workbook settings.
grep -v '^-e' "$RELEASE/requirements.txt" | sed "s#^\./#$RELEASE/#" > "$ENV/requirements-release.txt"
"$ENV/bin/python" -m pip install -q -r "$ENV/requirements-release.txt" -r "$HUB/requirements-hub.txt"
# What only slows every server's start (hub/requirements-hub-remove.txt says why).
"$ENV/bin/python" -m pip uninstall -q -y -r "$HUB/requirements-hub-remove.txt"
# JupyterLab shuts a notebook's kernel when its tab closes.
mkdir -p "$ENV/share/jupyter/lab/settings"
cp "$HUB/overrides.json" "$ENV/share/jupyter/lab/settings/overrides.json"

# 2. The proxy, from npm.
command -v configurable-http-proxy >/dev/null || npm install -g configurable-http-proxy

# 3. The class folder: one read-only copy of the data, the release, the hub's config.
mkdir -p "$CLASS/state" "$CLASS/data"
chmod 755 "$CLASS"
chmod 700 "$CLASS/state"
cp "$DATA"/*.mat "$CLASS/data/"
chown -R root:root "$CLASS/data"
chmod 755 "$CLASS/data" && chmod 444 "$CLASS/data"/*.mat
# The hub's config and its one source of settings, JupyterLab's overrides, its spawner and the
# grader's cgroup code that the spawner uses (the shared environment holds the student
# release, which leaves the grader out).
cp "$HUB/jupyterhub_config.py" "$HUB/hub_settings.py" "$HUB/overrides.json" "$HUB/workbook_spawner.py" "$HUB/sessions.py" "$CLASS/"
cp "$HUB/../workshop_lib/grading/limits.py" "$CLASS/workbook_limits.py"
# The live class view, a service the hub runs (hub/class_view.py).
cp "$HUB/class_view.py" "$HUB/class_view.html" "$HUB/class_view_config.py" "$CLASS/"
touch "$CLASS/students.txt"
# An older class's shared password is no use to the PAM login: gone, so nobody relies on it.
rm -f "$CLASS/password"
printf '[safe]\n\tdirectory = %s/workbook.git\n' "$CLASS" > "$CLASS/gitconfig"
chmod 644 "$CLASS/gitconfig"
WORKBOOK_ENV="$ENV" WORKBOOK_CLASS_DIR="$CLASS" "$HUB/publish.sh" "$RELEASE"
echo "installed: $ENV and $CLASS (next: hub/add_students.sh NAMES.txt; passwords in $CLASS/roster.txt)"
