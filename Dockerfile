# runout: one image for the API and the workers (docker-compose.yml picks the command).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/var/cache/numba

RUN apt-get update \
    && apt-get install -y --no-install-recommends build-essential \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md ./
COPY api_schemas ./api_schemas
COPY engine ./engine
COPY runout ./runout
COPY service ./service
COPY worker ./worker
RUN pip install --no-cache-dir ".[postgres]" \
    && useradd --create-home --uid 1000 runout \
    && mkdir -p /data /var/cache/numba \
    && chown runout /data /var/cache/numba

USER runout
WORKDIR /data
EXPOSE 8000
# The API; the worker service overrides this with `runout worker`.
CMD ["runout", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-worker"]
