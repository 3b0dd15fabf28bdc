# A club's deployment of kneetrack (docs/deployment.md): PostgreSQL, Redis, two API processes, two
# processing workers and nginx in front (deploy/nginx.conf, WebSockets included), every kneetrack
# container on one shared data volume. Only nginx is published, on 127.0.0.1 (never the LAN); the
# database and Redis are not published at all.
#   docker compose up --build -d      -> http://127.0.0.1:8000/ (API docs at /docs)
#   docker compose logs api-a         -> the one-time set-up link of the first admin
#   docker compose up --scale ...     -> see docs/deployment.md, "Scaling"
# One container, SQLite, nothing else (the laptop default, like `docker run` in the Dockerfile):
#   docker compose up --build laptop  -> http://127.0.0.1:8001/
# Change the passwords below (and in KNEETRACK_DATABASE_URL) before the first start on a real host.

x-kneetrack: &kneetrack
  build: .
  image: kneetrack:local
  environment:
    KNEETRACK_DATABASE_URL: postgresql+psycopg2://kneetrack:kneetrack@postgres:5432/kneetrack
    # jobs go to the workers through it; live sessions are shared by the API processes through it
    KNEETRACK_BROKER_URL: redis://redis:6379/0
    # log-in attempts counted across all processes (in memory, each process would count its own)
    KNEETRACK_RATE_LIMIT_STORAGE: redis://redis:6379/1
    KNEETRACK_DATA_DIR: /data
    KNEETRACK_MAX_UPLOAD_MB: "600"
    # The Host names the service answers (others: 400). For a domain, add it first, e.g.
    # "kneetrack.example.org,127.0.0.1,localhost" (the health checks below use 127.0.0.1).
    KNEETRACK_ALLOWED_HOSTS: "127.0.0.1,localhost,::1"
    # X-Forwarded-For/-Proto are believed from nginx only (its fixed address on the network below)
    KNEETRACK_FORWARDED_ALLOW_IPS: "172.30.57.10"
  volumes:
    - kneetrack-data:/data  # uploads, results, the live streams: the same folder for every process
  networks: [kneetrack]
  depends_on:
    postgres:
      condition: service_healthy
    redis:
      condition: service_healthy
  restart: unless-stopped

x-api-healthcheck: &api-healthcheck
  test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=3).status == 200 else 1)"]
  interval: 10s
  timeout: 5s
  start_period: 30s
  retries: 5

x-worker-healthcheck: &worker-healthcheck
  # the worker answers no HTTP: this checks that it reaches the broker. A worker that hangs is noticed
  # by the queue itself (no heartbeat: its jobs go to the other worker).
  test: ["CMD", "python", "-c", "import os, redis; redis.Redis.from_url(os.environ['KNEETRACK_BROKER_URL'], socket_timeout=3).ping()"]
  interval: 15s
  timeout: 5s
  start_period: 30s
  retries: 3

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: kneetrack
      POSTGRES_PASSWORD: kneetrack
      POSTGRES_DB: kneetrack
    volumes:
      - pgdata:/var/lib/postgresql/data
    networks: [kneetrack]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U kneetrack -d kneetrack"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7
    # appendonly: queued jobs survive a Redis restart (the workers also requeue what the database still
    # says is queued); no eviction: a job message must never be dropped to make room
    command: ["redis-server", "--appendonly", "yes", "--maxmemory-policy", "noeviction"]
    volumes:
      - redisdata:/data
    networks: [kneetrack]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  api-a: &api
    <<: *kneetrack
    # one server process per container; `--workers N` runs N of them in one container instead
    command: ["kneetrack", "serve", "--host", "0.0.0.0", "--port", "8000"]
    healthcheck: *api-healthcheck

  api-b: *api

  worker-a: &worker
    <<: *kneetrack
    command: ["kneetrack", "worker", "--threads", "1"]
    healthcheck: *worker-healthcheck
    # on SIGTERM a running job stops at its next progress report and is queued again; the worker waits
    # up to 30 s for that before Docker's SIGKILL (a killed worker's job is picked up again anyway)
    stop_grace_period: 40s

  worker-b: *worker

  nginx:
    image: nginx:1.27-alpine
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "127.0.0.1:8000:80"
    networks:
      kneetrack:
        ipv4_address: 172.30.57.10  # = KNEETRACK_FORWARDED_ALLOW_IPS above
    depends_on:
      api-a:
        condition: service_healthy
      api-b:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1/health"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

  # the laptop default in a container: one process, SQLite and files on its own volume, no broker
  laptop:
    build: .
    image: kneetrack:local
    profiles: [laptop]
    environment:
      KNEETRACK_DATA_DIR: /data
      KNEETRACK_ALLOWED_HOSTS: "127.0.0.1,localhost,::1"
    volumes:
      - laptopdata:/data
    ports:
      - "127.0.0.1:8001:8000"
    command: ["kneetrack", "serve", "--host", "0.0.0.0", "--port", "8000"]
    healthcheck: *api-healthcheck
    restart: unless-stopped

networks:
  kneetrack:
    ipam:
      config:
        - subnet: 172.30.57.0/24

volumes:
  pgdata:
  redisdata:
  kneetrack-data:
  laptopdata:
