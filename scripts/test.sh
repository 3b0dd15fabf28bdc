#!/usr/bin/env bash
# Set up (a .venv with kneetrack and its test extras) and run the whole test suite.
# This is the README's test command; .ci/run calls it.
source "$(dirname "$0")/_env.sh" test
exec "$PY" -m pytest -q "$@"
