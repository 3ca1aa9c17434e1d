# COMETS-PS node image: every host of a deployment (router, ground station, each UAV) runs it
# with its own command (compose.yaml, docs/deploy.md).
#
#     docker build -t comets-ps .
#     docker run --rm comets-ps comets launch deploy/missions/lousa.toml --role router ...
FROM python:3.11-slim

# OpenCV (headless) still links against GLib
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md ./
COPY blackboard ./blackboard
COPY comets_core ./comets_core
COPY aiip ./aiip
COPY dacle ./dacle
COPY uav_sim ./uav_sim
COPY deploy ./deploy
COPY benchmarks ./benchmarks
RUN pip install --no-cache-dir .
# the source tree also holds data that is not packaged (uav_sim/scenarios/*.toml); the
# mission files' relative paths (deploy/missions/...) resolve from here
ENV PYTHONPATH=/app
RUN python -c "from uav_sim.scenario import load_scenario; load_scenario('lousa')" \
    && comets launch --help > /dev/null

# the Zenoh router's port (router service only)
EXPOSE 7447
ENV PYTHONUNBUFFERED=1
CMD ["comets", "--help"]
