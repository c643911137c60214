# Tandem service image.
#   docker build -t tandem .                       (BASE_IMAGE defaults to python:3.11-slim)
#   docker build --build-arg BASE_IMAGE=tandem-base:bookworm -t tandem .   (local base, no registry)
#   docker run --read-only --tmpfs /tmp --cap-drop ALL -v tandem-jobs:/var/lib/tandem -p 8000:8000 tandem
# Any Debian-like base with python3 (3.11) and venv works: scripts/make_base_image.sh makes one.
ARG BASE_IMAGE=python:3.11-slim

# The build stage: the virtualenv, the package and the compiled step kernels. A CA bundle in
# docker/ca/host.crt (see its README) is used for the downloads here only: this stage is
# thrown away, and the final image copies /opt from it, never the CA.
FROM ${BASE_IMAGE} AS build
ENV PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/venv/bin:$PATH NUMBA_CACHE_DIR=/opt/numba-cache
WORKDIR /app
RUN if ! ldconfig -p | grep -q libgomp.so.1; then \
      apt-get update && apt-get install -y --no-install-recommends libgomp1 && rm -rf /var/lib/apt/lists/*; fi
COPY pyproject.toml README.md LICENSE NOTICE ./
COPY requirements/runtime.txt ./requirements/
COPY docker/ca/ /tmp/ca/
# The runtime lock, every file checked against its hash (setuptools, the build backend, too).
RUN if [ -f /tmp/ca/host.crt ]; then export PIP_CERT=/tmp/ca/host.crt; fi \
 && python3 -m venv /opt/venv && pip install --quiet --upgrade pip \
 && pip install --require-hashes --no-deps -r requirements/runtime.txt
COPY schemas ./schemas
COPY solver ./solver
COPY service ./service
# Installed (not editable) into the venv, so the kernels' source paths, which key numba's
# cache, are the same here and in the final image. Then the warm-up compiles them.
RUN pip install --no-deps --no-build-isolation . \
 && cd / && python3 -m service.warmup

# The image: the base, the OpenMP runtime, /opt from the build stage; nothing else.
FROM ${BASE_IMAGE}
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PATH=/opt/venv/bin:$PATH \
    TANDEM_HOST=0.0.0.0 TANDEM_PORT=8000 TANDEM_JOBS_DB=/var/lib/tandem/jobs.sqlite \
    NUMBA_CACHE_DIR=/opt/numba-cache NUMBA_CACHE_LOCATOR_CLASSES=service.numba_cache.ReadOnlyCacheLocator \
    MPLCONFIGDIR=/tmp/matplotlib
RUN if ! ldconfig -p | grep -q libgomp.so.1; then \
      apt-get update && apt-get install -y --no-install-recommends libgomp1 && rm -rf /var/lib/apt/lists/*; fi
COPY --from=build /opt /opt
# The jobs' store: a volume (anonymous unless one is named), writable under --read-only; mount
# a named volume there to keep jobs across containers.
RUN mkdir -p /var/lib/tandem && chown 10001:10001 /var/lib/tandem
VOLUME /var/lib/tandem
WORKDIR /tmp
# Numeric, so Kubernetes' runAsNonRoot can check it; owns nothing: the root stays read-only.
USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=15s --retries=3 \
  CMD ["python3", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status != 200)"]
CMD ["python3", "-m", "service"]
