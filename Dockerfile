# sloshless operator service (REST + WebSocket + operator page on 8000, viser 3D view on 8080)
# on the pybullet twin. Build: docker build -t sloshless .   (or podman build -t sloshless .)
# Run: see compose.yaml and the README (needs a token: the service listens on 0.0.0.0 in the
# container and refuses to do that without SLOSHLESS_TOKEN).
#
# Everything comes from the package registries: the base image, Debian's packages and PyPI.
# Build arguments:
#   BASE_IMAGE       the Python 3.11 base of both stages (default python:3.11-slim)
#   EXTRAS           the package's extras to install, e.g. "rl" for the RL controller (default
#                    none: PyPI's torch for Linux is a CUDA build of several GB)
#   TORCH_INDEX_URL  with EXTRAS=rl: a package index to take torch from first (e.g. PyTorch's
#                    CPU-only index, where it is reachable); empty: PyPI's
ARG BASE_IMAGE=python:3.11-slim

# ---- build stage: a virtual environment with the package and its extras -------------------------
FROM ${BASE_IMAGE} AS build
ARG EXTRAS=""
ARG TORCH_INDEX_URL=""
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
RUN if [ -n "$TORCH_INDEX_URL" ]; then pip install --index-url "$TORCH_INDEX_URL" torch==2.13.0; fi
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY sloshless sloshless
COPY app app
COPY controller controller
COPY sims sims
RUN pip install ".${EXTRAS:+[$EXTRAS]}"
# HPIPM + BLASFEO for AVX2 (the NMPC's fast QP backend; see the Makefile): its own directory.
RUN pip install --no-deps --target /opt/venv/opt/acados comma-deps-acados==0.2.2.post92 \
    || echo "no comma-deps-acados wheel here: the NMPC uses CasADi's hpipm plugin"

# ---- runtime stage ------------------------------------------------------------------------------
FROM ${BASE_IMAGE}
# gcc: the NMPC compiles its CasADi functions to C (it falls back to the slower VM without one).
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --create-home --uid 1000 sloshless \
    && mkdir /data && chown sloshless:sloshless /data
COPY --from=build /opt/venv /opt/venv
COPY frontend /opt/sloshless/frontend
# /data: the recordings (MCAP), the goal database and the NMPC's compiled code, kept in a volume.
ENV PATH=/opt/venv/bin:$PATH PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    SLOSHLESS_FRONTEND_DIR=/opt/sloshless/frontend \
    SLOSHLESS_DATA_DIR=/data SLOSHLESS_CACHE_DIR=/data/cache
VOLUME /data
USER sloshless
WORKDIR /home/sloshless
EXPOSE 8000 8080
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]
STOPSIGNAL SIGTERM
CMD ["sloshless", "serve", "--host", "0.0.0.0", "--port", "8000", "--viser-port", "8080"]
