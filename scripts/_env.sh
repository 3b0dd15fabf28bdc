# Sourced by scripts/test.sh and scripts/demo.sh: a virtual environment in .venv (created
# on first use) with kneetrack installed in editable mode plus the given extras, every
# dependency at the version constraints.txt pins (scripts/update_constraints.py writes it).
# Needs only Python 3.10+ with pip and venv.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PYTHON_BIN="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON_BIN" -m venv .venv
fi
PY="$ROOT/.venv/bin/python"
EXTRAS="${1:-}"
STAMP=".venv/.kneetrack-installed${EXTRAS:+-$EXTRAS}"
if [ ! -f "$STAMP" ] || [ pyproject.toml -nt "$STAMP" ] || [ constraints.txt -nt "$STAMP" ]; then
  "$PY" -m pip install -q --upgrade pip
  "$PY" -m pip install -q -c constraints.txt -e ".${EXTRAS:+[$EXTRAS]}"
  touch "$STAMP"
fi
# Bytecode for kneetrack itself: an editable install writes none, and where PYTHONDONTWRITEBYTECODE
# is set (as on our CI machines) every command would compile its ~60 modules again (~30 ms a run).
# Up-to-date files are skipped, so this is quick after the first time.
"$PY" -m compileall -q -j 0 backend/kneetrack
