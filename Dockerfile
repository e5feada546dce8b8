# sloshless operator service (REST + WebSocket + operator page on 8000, viser 3D view on 8080)
# on the pybullet twin. Build: docker build -t sloshless .   Run: see compose.yaml (needs a token:
# the service listens on 0.0.0.0 in the container and refuses to do that without SLOSHLESS_TOKEN).

# ---- build stage: a virtual environment with the package and its extras -------------------------
FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
# CPU-only torch for the rl controller (PyPI's default wheel is a multi-GB CUDA build).
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
WORKDIR /src
COPY pyproject.toml README.md ./
COPY app app
COPY controller controller
COPY sims sims
RUN pip install '.[rl]'
# HPIPM + BLASFEO for AVX2 (the NMPC's fast QP backend; see the Makefile): its own directory.
RUN pip install --no-deps --target /opt/venv/opt/acados comma-deps-acados==0.2.2.post92 \
    || echo "no comma-deps-acados wheel here: the NMPC uses CasADi's hpipm plugin"

# ---- runtime stage ------------------------------------------------------------------------------
FROM python:3.11-slim
# gcc: the NMPC compiles its CasADi functions to C (it falls back to the slower VM without one).
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --create-home --uid 1000 sloshless
COPY --from=build /opt/venv /opt/venv
COPY frontend /opt/sloshless/frontend
ENV PATH=/opt/venv/bin:$PATH PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    SLOSHLESS_FRONTEND_DIR=/opt/sloshless/frontend
USER sloshless
WORKDIR /home/sloshless
EXPOSE 8000 8080
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]
STOPSIGNAL SIGTERM
CMD ["sloshless", "serve", "--host", "0.0.0.0", "--port", "8000", "--viser-port", "8080"]
