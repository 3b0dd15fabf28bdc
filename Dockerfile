# kneetrack image: the API + dashboard (`kneetrack serve`, the default command) and the processing
# worker (`kneetrack worker`), one image for both. The laptop default, one container on SQLite:
#   docker build -t kneetrack . && docker run -p 127.0.0.1:8000:8000 -v kneetrack-data:/data kneetrack
# (publish on 127.0.0.1: "-p 8000:8000" would put the service on every network the host is on).
# It answers the Host names in KNEETRACK_ALLOWED_HOSTS (default 127.0.0.1, localhost, ::1); behind a
# reverse proxy for a domain: -e KNEETRACK_ALLOWED_HOSTS=kneetrack.example.org (docs/service.md).
# A club's deployment (PostgreSQL, Redis, two API processes, two workers, nginx): docker compose up
# (docker-compose.yml, docs/deployment.md; the workers' health check replaces the HTTP one below).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    KNEETRACK_DATA_DIR=/data \
    NUMBA_CACHE_DIR=/tmp/numba-cache

WORKDIR /src
# Exact versions of every dependency (constraints.txt, scripts/update_constraints.py), then a
# regular (non-editable) install: the image runs the installed package, not this source tree.
COPY constraints.txt pyproject.toml setup.py MANIFEST.in README.md LICENSE ./
COPY backend ./backend
COPY frontend ./frontend
COPY sample_sessions ./sample_sessions
RUN pip install -c constraints.txt ".[postgres]" \
    && cd / && rm -rf /src \
    && useradd --create-home --uid 1000 kneetrack \
    && mkdir -p /data && chown kneetrack /data

WORKDIR /data
USER kneetrack
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=5 \
    CMD python -c "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=3).status == 200 else 1)"
# 0.0.0.0 inside the container, so that the published port reaches it; the host decides where it
# is published (127.0.0.1 above and in docker-compose.yml).
CMD ["kneetrack", "serve", "--host", "0.0.0.0", "--port", "8000"]
