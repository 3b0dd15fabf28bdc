#!/usr/bin/env bash
# Set up (a .venv with kneetrack) and run the dashboard with the sample session loaded:
# SQLite and files on disk under ./kneetrack-data. Open the one-time log-in link it prints.
source "$(dirname "$0")/_env.sh" ""  # (an explicit empty argument: no extras, and not our "$@")
exec "$PY" -m kneetrack demo "$@"
