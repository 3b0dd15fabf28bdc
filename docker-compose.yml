# kneetrack with PostgreSQL. Data on named volumes (database and uploaded files), health checks on both.
# The app is published on 127.0.0.1 only (never the LAN); the database is not published at all.
#   docker compose up --build     -> http://127.0.0.1:8000/ (API docs at /docs)
#   docker compose run --rm --service-ports app kneetrack demo --host 0.0.0.0   (sample session loaded)
services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: kneetrack
      POSTGRES_PASSWORD: kneetrack
      POSTGRES_DB: kneetrack
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U kneetrack -d kneetrack"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  app:
    build: .
    environment:
      KNEETRACK_DATABASE_URL: postgresql+psycopg2://kneetrack:kneetrack@db:5432/kneetrack
      KNEETRACK_DATA_DIR: /data
      KNEETRACK_MAX_UPLOAD_MB: "600"
      # The Host names the service answers (others: 400). Published on 127.0.0.1 only (below); for a
      # reverse proxy with a domain, add it here, e.g. "kneetrack.example.org,127.0.0.1,localhost".
      KNEETRACK_ALLOWED_HOSTS: "127.0.0.1,localhost,::1"
    volumes:
      - appdata:/data
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      db:
        condition: service_healthy
    command: ["kneetrack", "serve", "--host", "0.0.0.0", "--port", "8000"]
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=3).status == 200 else 1)"]
      interval: 10s
      timeout: 3s
      start_period: 20s
      retries: 5
    restart: unless-stopped

volumes:
  pgdata:
  appdata:
