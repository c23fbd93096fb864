# The Coachable study server. Build: docker build -t coachable .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 COACHABLE_TORCH_THREADS=1
WORKDIR /app

# torch first and pinned, as the Makefile does; pass --build-arg TORCH_INDEX=... to use
# the PyTorch project's CPU-only wheel index instead of the default one.
ARG TORCH_INDEX=""
RUN pip install --no-cache-dir torch==2.13.0 ${TORCH_INDEX:+--index-url $TORCH_INDEX}

COPY pyproject.toml README.md ./
COPY agents agents
COPY envs envs
COPY simulation simulation
COPY server server
COPY coachable coachable
COPY web web
COPY migrations migrations
RUN pip install --no-cache-dir -e '.[postgres]'

RUN useradd --create-home coachable && mkdir /data && chown coachable /data
USER coachable
VOLUME /data
EXPOSE 8000
CMD ["coachable", "serve", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/coachable.db"]
