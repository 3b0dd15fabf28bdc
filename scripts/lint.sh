#!/usr/bin/env bash
# The linter (ruff, configured in pyproject.toml) over the package, the tests and the benchmarks.
source "$(dirname "$0")/_env.sh" test
exec "$ROOT/.venv/bin/ruff" check "$ROOT"
