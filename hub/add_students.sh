#!/usr/bin/env bash
# Create one system user per student, as root:  hub/add_students.sh NAMES.txt
# NAMES.txt: one user name a line (lowercase letters, digits, _ and -). Homes are mode 700
# (UMASK=077): no student reads another's work. The names go into the hub's allowed list.
set -euo pipefail
[ "$(id -u)" = 0 ] || { echo "error: run hub/add_students.sh as root (it creates system users)" >&2; exit 2; }
CLASS="${WORKBOOK_CLASS_DIR:-/srv/workbook}"
HOMES=()                       # WORKBOOK_HOMES: another folder for the homes than /home
[ -n "${WORKBOOK_HOMES:-}" ] && HOMES=(-b "$WORKBOOK_HOMES")
while read -r name; do
    [ -z "$name" ] && continue
    case "$name" in \#*) continue;; esac
    if ! [[ "$name" =~ ^[a-z_][a-z0-9_-]{0,31}$ ]]; then
        echo "error: '$name' is not a valid user name (lowercase letters, digits, _ and -)" >&2
        exit 2
    fi
    id "$name" >/dev/null 2>&1 || useradd -m "${HOMES[@]}" -K UMASK=077 -s /bin/bash "$name"
    grep -qx "$name" "$CLASS/students.txt" 2>/dev/null || echo "$name" >> "$CLASS/students.txt"
done < "$1"
echo "students: $(grep -c . "$CLASS/students.txt") in $CLASS/students.txt (restart the hub to let new ones in)"
