# Tandem service image. BASE_IMAGE lets the build use a local base where no registry is reachable.
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app

# Dependencies first (from the lock), so source edits do not reinstall them.
COPY pyproject.toml constraints.txt README.md ./
COPY schemas ./schemas
COPY solver ./solver
COPY service ./service
RUN python -m pip install -c constraints.txt . \
 && useradd --create-home --uid 10001 tandem

USER tandem
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status != 200)"
CMD ["uvicorn", "service.app:app", "--host", "0.0.0.0", "--port", "8000"]
