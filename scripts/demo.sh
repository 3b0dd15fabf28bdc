#!/usr/bin/env bash
# Set up (a .venv with kneetrack) and run the dashboard with the sample session loaded:
# SQLite and files on disk under ./kneetrack-data. Open http://127.0.0.1:8000/ .
source "$(dirname "$0")/_env.sh" ""  # (an explicit empty argument: no extras, and not our "$@")
exec "$PY" -m kneetrack demo "$@"
