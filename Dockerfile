# syntax=docker/dockerfile:1
# Dolly Studio in one image: the studio (`dolly up` / `dolly serve`), training workers
# (`dolly worker`) and robot agents (`dolly agent`) all run from it; docker-compose.yml
# starts each with its own command. docs/deploy.md explains the whole setup.
#
#   docker build -t dolly-studio .
#   docker run --rm -e DOLLY_SECRET_KEY="$(openssl rand -hex 32)" \
#       -p 8000:8000 -p 8080:8080 -v dolly-data:/data dolly-studio
#
# The second line is `make run` in a container: the studio on SQLite in the `dolly-data`
# volume, with a worker, the twin robot and the 3D viewer.

# -- the browser UI -----------------------------------------------------------------------
# Built from the committed OpenAPI spec (frontend/openapi.json, kept current by a test),
# so this stage needs no Python.
FROM node:20-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json frontend/.npmrc ./
RUN npm ci --no-audit --no-fund --loglevel=error
COPY frontend/ ./
RUN npm run build

# -- the Python environment ---------------------------------------------------------------
# A virtual environment built here and copied whole into the runtime stage, so compilers
# never reach the final image (they are only used where a pinned package has no wheel for
# the platform, e.g. pybullet on some arm64 machines).
FROM python:3.11-slim AS python
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
RUN apt-get update \
    && apt-get install --yes --no-install-recommends build-essential \
    && rm -rf /var/lib/apt/lists/*
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
# torch first, from PyTorch's CPU wheel index: PyPI's torch for Linux pulls in gigabytes of
# CUDA libraries that a CPU training worker never uses. Its own layer, so that editing the
# sources does not download it again.
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
WORKDIR /src
COPY pyproject.toml README.md ./
COPY app/ app/
COPY robot/ robot/
COPY worker/ worker/
# The versions pinned in pyproject.toml, the S3 storage extra (DOLLY_STORAGE_URL=s3://...),
# and the CPU index again so that nothing in the resolution falls back to a CUDA torch.
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu '.[s3]'

# -- the runtime --------------------------------------------------------------------------
FROM python:3.11-slim AS runtime
COPY --from=python /opt/venv /opt/venv
COPY --from=frontend /src/frontend/dist /opt/dolly/frontend/dist
# A user of its own: nothing in the studio, a worker or an agent needs root. /data is the
# studio's data folder (a volume in compose), /agent a robot agent's deployed policy.
RUN useradd --create-home --uid 1000 --user-group dolly \
    && mkdir -p /data /agent \
    && chown dolly:dolly /data /agent
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    DOLLY_HOST=0.0.0.0 \
    DOLLY_DATA_DIR=/data \
    DOLLY_FRONTEND_DIR=/opt/dolly/frontend/dist \
    NUMBA_CACHE_DIR=/home/dolly/.cache/numba
# The batched env's compiled step (numba) is cached where the user can write: the
# packages under /opt/venv are read-only to it.
# DOLLY_HOST is 0.0.0.0 so that the published ports reach the server; the studio then
# refuses to start until DOLLY_SECRET_KEY is set to a secret of your own.
USER dolly
WORKDIR /home/dolly
# 8000: the API and the browser UI; 8080: the 3D viewer (viser), which the UI embeds.
EXPOSE 8000 8080
# The image has no curl: Python asks the studio's health route. Containers that run a
# worker or an agent have nothing on port 8000; compose turns this check off for them.
HEALTHCHECK --interval=10s --timeout=5s --start-period=120s --retries=3 \
    CMD python -c "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/api/health' % os.environ.get('DOLLY_PORT', '8000'), timeout=4)"
CMD ["dolly", "up"]
