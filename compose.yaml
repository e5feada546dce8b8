# sloshless on the pybullet twin.   docker compose up --build   (or: podman compose up --build)
# The token comes from .env (one line: SLOSHLESS_TOKEN=<at least 8 characters>); the service
# refuses to listen on the container's 0.0.0.0 without it. Open http://localhost:8000/ and
# enter the token on the page. Publish on "127.0.0.1:8000:8000" instead to keep it local.
services:
  sloshless:
    build: .
    image: sloshless:latest
    command: ["sloshless", "serve", "--host", "0.0.0.0", "--port", "8000", "--viser-port", "8080"]
    env_file: [.env]
    ports:
      - "8000:8000"   # REST API, /ws/telemetry, operator page
      - "8080:8080"   # viser 3D view
    volumes:
      - sloshless-data:/data   # recordings, goal database, NMPC code cache
    # the control loop runs as a real-time task (loop_scheduling: fifo); without these it
    # runs as an ordinary one and the service says so once
    cap_add: [SYS_NICE]
    ulimits:
      rtprio: 60
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 15s
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 60s

volumes:
  sloshless-data:
