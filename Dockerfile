# One image for the API and the workers (docker-compose.yml runs it twice with different commands).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    TUBES_DATA_DIR=/data \
    NUMBA_CACHE_DIR=/tmp/numba-cache

RUN useradd --create-home --uid 1000 tubes && mkdir /data && chown tubes /data
WORKDIR /srv/tubes

# Dependencies first, so that a code change does not reinstall numpy, numba and friends: exactly
# the service lock (the versions the tests ran, every file checked against its sha256).
COPY requirements/service.lock requirements/service.lock
RUN pip install --require-hashes --no-deps -r requirements/service.lock

COPY pyproject.toml README.md ./
COPY app ./app
COPY worker ./worker
COPY web ./web
# Editable: the map router serves web/ from next to the package. The lock's setuptools builds it.
RUN pip install --no-deps --no-build-isolation -e .

USER tubes
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
    CMD python -c "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4).status != 200)"
CMD ["tubes", "serve", "--host", "0.0.0.0", "--port", "8000"]
