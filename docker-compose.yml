# Coachable with docker-compose.
#   docker-compose up -d app                  # SQLite in the coachable-data volume
#   echo POSTGRES_PASSWORD=... > .env; docker-compose --profile postgres up -d app-postgres
# (without a password the postgres container refuses to start)
# Behind a TLS proxy on the host (docs/deploy.md), put COACHABLE_PUBLIC_URL=https://... and
# COACHABLE_BEHIND_TLS=true into .env too.
x-proxied: &proxied
  # The host's proxy reaches the container through Docker's bridge, not from 127.0.0.1, so the
  # server trusts its X-Forwarded-* from any address: only the host can reach the loopback port.
  FORWARDED_ALLOW_IPS: "*"
  COACHABLE_PUBLIC_URL: ${COACHABLE_PUBLIC_URL:-}
  COACHABLE_BEHIND_TLS: ${COACHABLE_BEHIND_TLS:-false}

services:
  app:
    build: .
    image: coachable:latest
    environment:
      <<: *proxied
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - coachable-data:/data
    restart: unless-stopped

  db:
    image: postgres:16
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: coachable
      POSTGRES_DB: coachable
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-}
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U coachable -d coachable"]
      interval: 5s
      retries: 10
    restart: unless-stopped

  app-postgres:
    image: coachable:latest
    build: .
    profiles: ["postgres"]
    depends_on:
      db:
        condition: service_healthy
    environment:
      <<: *proxied
      DATABASE_URL: postgresql+psycopg://coachable:${POSTGRES_PASSWORD:-}@db/coachable
    command: ["sh", "-c", "coachable db upgrade && coachable serve --host 0.0.0.0 --port 8000"]
    ports:
      - "127.0.0.1:8000:8000"
    restart: unless-stopped

volumes:
  coachable-data:
  postgres-data:
