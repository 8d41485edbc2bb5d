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
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ]; then
  echo "[glassrecon] installing glassrecon[$EXTRAS] into $VENV" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip >&2
  "$VENV/bin/python" -m pip install -q -e "$ROOT[$EXTRAS]" >&2
  touch "$STAMP"
fi
export PATH="$VENV/bin:$PATH"
