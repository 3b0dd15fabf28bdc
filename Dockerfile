# kneetrack service image: the API + dashboard (uvicorn, one process).
#   docker build -t kneetrack . && docker run -p 8000:8000 -v kneetrack-data:/data kneetrack
# With PostgreSQL: docker compose up (see docker-compose.yml).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    KNEETRACK_DATA_DIR=/data \
    NUMBA_CACHE_DIR=/tmp/numba-cache

WORKDIR /app
# Dependencies first (cached layer), then the code.
COPY pyproject.toml README.md ./
COPY backend ./backend
COPY frontend ./frontend
COPY sample_sessions ./sample_sessions
RUN pip install -e ".[postgres]" \
    && useradd --create-home --uid 1000 kneetrack \
    && mkdir -p /data && chown kneetrack /data

USER kneetrack
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=5 \
    CMD python -c "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=3).status == 200 else 1)"
CMD ["kneetrack", "serve", "--host", "0.0.0.0", "--port", "8000"]
