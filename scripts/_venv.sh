# Sourced by scripts/demo and scripts/test: make .venv (if missing) and install the project into it.
# Needs only python3 (>= 3.11) with venv and pip, and the package registries.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-python3}"
VENV="$ROOT/.venv"
if [ ! -x "$VENV/bin/python" ]; then
  echo "[glassrecon] creating $VENV" >&2
  "$PY" -m venv "$VENV"
fi
EXTRAS="${1:-dev}"
STAMP="$VENV/.glassrecon-installed-$EXTRAS"
# (Re)install when this set of extras was never installed or pyproject.toml changed since.
# GLASSRECON_INSTALL_LOG=FILE (scripts/demo sets it): pip's output goes to FILE, and only its
# last lines are shown if it fails, so a new user sees one line instead of the installer's.
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ]; then
  LOG="${GLASSRECON_INSTALL_LOG:-}"
  if [ -n "$LOG" ]; then
    mkdir -p "$(dirname "$LOG")"
    echo "[glassrecon] installing glassrecon[$EXTRAS] into $VENV (a few minutes the first time; log: $LOG)" >&2
    if ! { "$VENV/bin/python" -m pip install -q --upgrade pip \
           && "$VENV/bin/python" -m pip install -q -e "$ROOT[$EXTRAS]"; } >>"$LOG" 2>&1; then
      echo "[glassrecon] the installation failed; the end of $LOG:" >&2
      tail -n 25 "$LOG" >&2
      exit 1
    fi
  else
    echo "[glassrecon] installing glassrecon[$EXTRAS] into $VENV" >&2
    "$VENV/bin/python" -m pip install -q --upgrade pip >&2
    "$VENV/bin/python" -m pip install -q -e "$ROOT[$EXTRAS]" >&2
  fi
  touch "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
