# Dolly Studio on PostgreSQL: the studio, N training workers and a twin robot's agent.
#
#   echo "DOLLY_SECRET_KEY=$(openssl rand -hex 32)" > .env
#   echo "POSTGRES_PASSWORD=$(openssl rand -hex 16)" >> .env
#   docker compose up -d --scale worker=4
#
# then http://HOST:8000 (the 3D viewer on :8080). docs/deploy.md explains every part:
# the variables, workers on other machines, S3 storage, backups and upgrades.
# tests/test_deploy.py checks this file's structure (services, health gates, ports,
# volumes, and that every command parses with the real `dolly` parser); no Docker engine
# runs on the build machine, so it is not started there.

# The project's name: the volumes are dolly_postgres-data, dolly_dolly-data, dolly_twin-state.
name: dolly

# One image for every Dolly service; `build` on each, so `docker compose up` builds it if
# it is missing (the build cache makes the repeats instant).
x-dolly: &dolly
  image: ${DOLLY_IMAGE:-dolly-studio:latest}
  build: .
  # A tiny init as PID 1: it forwards SIGTERM (a worker puts its job back in the queue, the
  # agent stops its robot) and reaps the learners' subprocesses.
  init: true
  restart: unless-stopped

# The database, as every Dolly service reaches it. The password goes into this URL as it
# is, so keep it to letters and digits (`openssl rand -hex 16`).
x-database-url: &database-url postgresql+psycopg://${POSTGRES_USER:-dolly}:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/${POSTGRES_DB:-dolly}

# What the studio and its workers share: the database and the storage. A variable with no
# value is passed through from the shell or .env only when set there (and is otherwise
# unset in the container): unset DOLLY_STORAGE_URL means the data folder, the shared
# `dolly-data` volume. AWS_* are boto3's own credentials for an S3-compatible store.
x-dolly-environment: &dolly-environment
  DOLLY_DATA_DIR: /data
  DOLLY_DATABASE_URL: *database-url
  DOLLY_STORAGE_URL:
  DOLLY_S3_ENDPOINT_URL:
  AWS_ACCESS_KEY_ID:
  AWS_SECRET_ACCESS_KEY:
  AWS_DEFAULT_REGION:

services:
  postgres:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: ${POSTGRES_USER:-dolly}
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}
      POSTGRES_DB: ${POSTGRES_DB:-dolly}
    # Loopback only by default. Workers on other machines need it: POSTGRES_ADDRESS=0.0.0.0
    # (on a network you trust, with a strong password; docs/deploy.md).
    ports:
      - "${POSTGRES_ADDRESS:-127.0.0.1}:${POSTGRES_PORT:-5432}:5432"
    volumes:
      - postgres-data:/var/lib/postgresql/data
    # `$$` reaches the container as `$`: the check reads the container's own variables.
    healthcheck:
      test: ["CMD-SHELL", "pg_isready --username=$${POSTGRES_USER} --dbname=$${POSTGRES_DB}"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 30s

  # The API and browser UI on :8000 and the 3D viewer on :8080. Its worker and twin run
  # as services of their own below. Starting it upgrades the database to the newest
  # migration; the workers and the twin wait for it to be healthy, so it goes first.
  studio:
    <<: *dolly
    command: ["dolly", "up", "--no-worker", "--no-twin"]
    environment:
      <<: *dolly-environment
      DOLLY_HOST: 0.0.0.0
      # Beyond loopback the studio refuses the shipped default secret (app/core/config.py).
      DOLLY_SECRET_KEY: ${DOLLY_SECRET_KEY:?set DOLLY_SECRET_KEY in .env (openssl rand -hex 32)}
      # The Host names the studio answers to (DNS-rebinding protection): `studio` for the
      # twin's agent, and the names browsers use, from .env.
      DOLLY_ALLOWED_HOSTS: studio,${DOLLY_ALLOWED_HOSTS:-}
      # The UI embeds the viewer at this port on the host the page came from, so the
      # published port and the viewer's own must be the same number.
      DOLLY_VIEWER_PORT: ${DOLLY_VIEWER_PORT:-8080}
    ports:
      - "${STUDIO_PORT:-8000}:8000"
      - "${DOLLY_VIEWER_PORT:-8080}:${DOLLY_VIEWER_PORT:-8080}"
    volumes:
      - dolly-data:/data
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)
      interval: 10s
      timeout: 5s
      retries: 3
      # The first start records 10 sample demos before it serves.
      start_period: 120s

  # Training workers: `docker compose up -d --scale worker=N`. Each claims jobs from the
  # queue in PostgreSQL; a worker's id is its container's hostname and pid, so replicas
  # need no names, and none publishes a port.
  worker:
    <<: *dolly
    command: ["dolly", "worker"]
    # Training yields the CPU to the studio and the twin (the default is 1024).
    cpu_shares: 256
    environment:
      <<: *dolly-environment
    volumes:
      - dolly-data:/data
    deploy:
      replicas: ${WORKERS:-2}
    # SIGTERM stops the job at its next check (within a heartbeat) and queues it again,
    # to resume from its checkpoint on another worker.
    stop_grace_period: 30s
    depends_on:
      postgres:
        condition: service_healthy
      studio:
        condition: service_healthy
    # The image's check asks port 8000, where a worker serves nothing.
    healthcheck:
      disable: true

  # The twin robot's agent, as `dolly up` runs it: registered as robot `twin` on first
  # start and given a fresh token on every start (--register works in the studio's
  # database, so the token is never written down). Keep it at one replica: a second
  # connection for the same robot replaces the first.
  twin:
    <<: *dolly
    command:
      - dolly
      - agent
      - --studio
      - http://studio:8000
      - --name
      - twin
      - --backend
      - twin
      - --state-dir
      - /agent
      - --register
      # Its priority comes from `cpu_shares` below: the image's user may not raise a nice value.
      - --nice
      - "0"
    # The control loop keeps time on busy cores (docs/robot.md, "A busy machine"): under
    # contention the twin's container gets 16 times a worker's share of the CPU.
    cpu_shares: 4096
    environment:
      DOLLY_DATABASE_URL: *database-url
    volumes:
      - twin-state:/agent
    depends_on:
      postgres:
        condition: service_healthy
      studio:
        condition: service_healthy
    healthcheck:
      disable: true

volumes:
  # PostgreSQL's cluster: the demos' metadata, datasets, jobs, policies, robots.
  postgres-data:
  # The studio's data folder, shared by the studio and every worker: demo files, exports,
  # checkpoints, policies, run series (unless DOLLY_STORAGE_URL puts them in S3).
  dolly-data:
  # The twin agent's deployed policy, kept across restarts.
  twin-state:
