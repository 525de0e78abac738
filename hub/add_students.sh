#!/usr/bin/env bash
# Create one system user per student, each with a password of their own, as root:
#   hub/add_students.sh NAMES.txt        NAMES.txt: one user name a line
#   hub/add_students.sh --reset NAME     a new password for one student (a forgotten one)
# Homes are mode 700 (UMASK=077): no student reads another's work. Each new student gets a
# random password (set with chpasswd, checked by the hub's PAM authenticator), written with
# their name into WORKBOOK_CLASS_DIR/roster.txt (mode 600, root's: the instructor hands each
# line to its student). The names go into the hub's allowed list (students.txt); the users
# join the group workbook-students (sshd: DenyGroups workbook-students keeps them off ssh).
# WORKBOOK_DISK_QUOTA=1G (with the quota tools and quotas on the homes' file system): a limit
# per home; without it, said so.
set -euo pipefail
[ "$(id -u)" = 0 ] || { echo "error: run hub/add_students.sh as root (it creates system users)" >&2; exit 2; }
CLASS="${WORKBOOK_CLASS_DIR:-/srv/workbook}"
ROSTER="$CLASS/roster.txt"
GROUP=workbook-students
HOMES=()                       # WORKBOOK_HOMES: another folder for the homes than /home
[ -n "${WORKBOOK_HOMES:-}" ] && HOMES=(-b "$WORKBOOK_HOMES")
[ -d "$CLASS" ] || { echo "error: $CLASS: no class folder (run hub/install.sh first)" >&2; exit 2; }
umask 077
touch "$ROSTER"
chown root:root "$ROSTER"
chmod 600 "$ROSTER"

new_password() {               # 16 random characters (96 bits) from the system's python
    "${WORKBOOK_PYTHON:-/usr/bin/python3}" -c "import secrets; print(secrets.token_urlsafe(12))"
}

set_password() {               # NAME: a new random password, set and written to the roster
    local name="$1" password
    password="$(new_password)"
    printf '%s:%s\n' "$name" "$password" | chpasswd
    # The roster is rewritten whole (a temporary file beside it, then renamed): never half.
    { grep -v "^$name " "$ROSTER" || true; printf '%s %s\n' "$name" "$password"; } > "$ROSTER.new"
    chmod 600 "$ROSTER.new"
    mv "$ROSTER.new" "$ROSTER"
}

valid_name() {
    [[ "$1" =~ ^[a-z_][a-z0-9_-]{0,31}$ ]] || {
        echo "error: '$1' is not a valid user name (lowercase letters, digits, _ and -)" >&2
        exit 2; }
}

if [ "${1:-}" = --reset ]; then
    [ $# -eq 2 ] || { echo "usage: hub/add_students.sh --reset NAME" >&2; exit 2; }
    valid_name "$2"
    grep -qx "$2" "$CLASS/students.txt" 2>/dev/null && id "$2" >/dev/null 2>&1 || {
        echo "error: $2 is not a student of this class ($CLASS/students.txt)" >&2; exit 2; }
    set_password "$2"
    echo "new password for $2 in $ROSTER (the old one no longer logs in)"
    exit 0
fi
[ $# -eq 1 ] && [ -f "$1" ] || { echo "usage: hub/add_students.sh NAMES.txt | --reset NAME" >&2; exit 2; }
getent group "$GROUP" >/dev/null || groupadd "$GROUP"
QUOTA="${WORKBOOK_DISK_QUOTA:-}"
if [ -n "$QUOTA" ] && ! command -v setquota >/dev/null; then
    echo "note: WORKBOOK_DISK_QUOTA is set but the quota tools are missing (apt-get install quota): no disk limit per home" >&2
    QUOTA=""
fi
created=0
while read -r name; do
    [ -z "$name" ] && continue
    case "$name" in \#*) continue;; esac
    valid_name "$name"
    if ! id "$name" >/dev/null 2>&1; then
        useradd -m "${HOMES[@]}" -K UMASK=077 -s /bin/bash -G "$GROUP" "$name"
        set_password "$name"
        created=$((created + 1))
    elif ! grep -q "^$name " "$ROSTER"; then
        echo "note: $name already exists and is not in the roster: its password is left as it is" >&2
    fi
    if [ -n "$QUOTA" ]; then
        home="$(getent passwd "$name" | cut -d: -f6)"
        setquota -u "$name" "$QUOTA" "$QUOTA" 0 0 "$(df --output=target "$home" | tail -1)" ||
            echo "note: no disk quota for $name (quotas are off on the file system of $home)" >&2
    fi
    grep -qx "$name" "$CLASS/students.txt" 2>/dev/null || echo "$name" >> "$CLASS/students.txt"
done < "$1"
chmod 644 "$CLASS/students.txt"
echo "students: $(grep -c . "$CLASS/students.txt") in $CLASS/students.txt, $created new; their passwords in $ROSTER (root only; restart the hub to let new ones in)"
