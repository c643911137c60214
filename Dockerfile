# Tandem service image.
#   docker build -t tandem .                       (BASE_IMAGE defaults to python:3.11-slim)
#   docker build --build-arg BASE_IMAGE=tandem-base:bookworm -t tandem .   (local base, no registry)
#   docker run -p 8000:8000 tandem
# Any Debian-like base with python3 (3.11) and venv works: scripts/make_base_image.sh makes one.
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/venv/bin:$PATH TANDEM_HOST=0.0.0.0 TANDEM_PORT=8000 NUMBA_CACHE_DIR=/opt/numba-cache
WORKDIR /app

# pinocchio's wheels need the OpenMP runtime.
RUN if ! ldconfig -p | grep -q libgomp.so.1; then \
      apt-get update && apt-get install -y --no-install-recommends libgomp1 && rm -rf /var/lib/apt/lists/*; fi

# Pinned dependencies from the lock first, so source edits do not reinstall them. A CA bundle
# in docker/ca/host.crt (see its README) is used for the downloads and not kept.
COPY pyproject.toml constraints.txt README.md ./
COPY docker/ca/ /tmp/ca/
RUN if [ -f /tmp/ca/host.crt ]; then export PIP_CERT=/tmp/ca/host.crt; fi \
 && python3 -m venv /opt/venv && pip install --quiet --upgrade pip \
 && python3 -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > /tmp/runtime.txt \
 && pip install -c constraints.txt -r /tmp/runtime.txt "setuptools>=68" \
 && rm -rf /tmp/ca
COPY schemas ./schemas
COPY solver ./solver
COPY service ./service
# The step kernels (solver/kernels.py) are compiled here, once, into NUMBA_CACHE_DIR: the
# service's start-up warm-up then only loads them.
RUN pip install --no-deps --no-build-isolation . \
 && useradd --create-home --uid 10001 tandem \
 && python3 -c "from service.warmup import warm_up; warm_up()" \
 && chown -R tandem /opt/numba-cache

USER tandem
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD python3 -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status != 200)"
CMD ["python3", "-m", "service"]
