#!/usr/bin/env bash
# Warm the class before the bell (README, "Warm before the bell"), as root, while the hub runs:
#   hub/warm.sh [--students FILE] [--parallel N] [--no-pull] ...   (hub/warm.sh --help)
# Every listed student's server started through the hub's REST API, their workbook pulled,
# the class cache rebuilt; by the class's shared python (WORKBOOK_ENV), the kernels' own.
set -euo pipefail
[ "$(id -u)" = 0 ] || { echo "error: run hub/warm.sh as root (it reads the hub's warm-up token)" >&2; exit 2; }
HUB="$(cd "$(dirname "$0")" && pwd)"
ENV="${WORKBOOK_ENV:-/opt/workbook-venv}"
[ -x "$ENV/bin/python" ] || { echo "error: $ENV: no shared environment (run hub/install.sh)" >&2; exit 2; }
exec "$ENV/bin/python" "$HUB/warm_class.py" "$@"
