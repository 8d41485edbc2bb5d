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
STAMP="$VENV/.glassrecon-installed"
# Reinstall when pyproject.toml changed since the last install.
if [ ! -f "$STAMP" ] || [ "$ROOT/pyproject.toml" -nt "$STAMP" ] || [ "${1:-}" != "${INSTALLED_EXTRAS:-}" -a ! -f "$STAMP.$1" ]; then
  echo "[glassrecon] installing glassrecon[$1] into $VENV" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip >&2
  "$VENV/bin/python" -m pip install -q -e "$ROOT[$1]" >&2
  touch "$STAMP" "$STAMP.$1"
fi
export PATH="$VENV/bin:$PATH"
