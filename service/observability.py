"""Prometheus metrics (multiprocess-safe under several workers) and JSON log lines."""

from __future__ import annotations

import contextvars
import json
import logging
import os
import sys
import time

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
    multiprocess,
)

request_id: contextvars.ContextVar[str] = contextvars.ContextVar("request_id", default="-")

REQUESTS = Counter("tandem_requests_total", "HTTP requests", ["method", "route", "status"])
LATENCY = Histogram(
    "tandem_request_seconds",
    "HTTP request latency",
    ["method", "route"],
    buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60),
)
PLAN_SECONDS = Histogram(
    "tandem_plan_seconds",
    "Planning time per request",
    ["mode"],
    buckets=(0.05, 0.1, 0.25, 0.5, 1, 2, 5, 10, 30, 60),
)
PLAN_FAILURES = Counter(
    "tandem_plan_failures_total",
    "Plans that ended as status failed, by failure kind",
    ["mode", "reason"],
)
REJECTIONS = Counter("tandem_rejections_total", "Requests refused before planning", ["reason"])
WORK_IN_FLIGHT = Gauge(
    "tandem_work_in_flight",
    "Requests running or queued in a worker pool",
    ["pool"],
    multiprocess_mode="livesum",
)
JOB_STREAMS = Gauge("tandem_job_streams", "Job event streams open", multiprocess_mode="livesum")
JOB_POLLERS = Gauge(
    "tandem_job_pollers",
    "Jobs whose state a process reads for its event streams (one poller per job)",
    multiprocess_mode="livesum",
)


KNOWN_METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})


def metric_labels(scope) -> tuple[str, str]:
    """(method, route) as bounded labels: a known method and the matched route template,
    else "other" (a made-up method or path must not mint a new time series)."""
    method = scope["method"] if scope["method"] in KNOWN_METHODS else "other"
    route = getattr(scope.get("route"), "path", None)  # FastAPI's routes: the template
    if route is None and "endpoint" in scope:
        route = scope["path"]  # Starlette's own (/docs, /openapi.json): no parameters
    return method, route or "other"


def metrics_payload() -> tuple[bytes, str]:
    """The exposition text; aggregated over uvicorn's worker processes when
    PROMETHEUS_MULTIPROC_DIR is set."""
    if os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        registry = CollectorRegistry()
        multiprocess.MultiProcessCollector(registry)
        return generate_latest(registry), CONTENT_TYPE_LATEST
    return generate_latest(), CONTENT_TYPE_LATEST


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        line = {
            "ts": round(time.time(), 3),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
            "request_id": request_id.get(),
        }
        line.update(getattr(record, "fields", {}))
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line)


def configure_logging(level: str = "info") -> None:
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(JsonFormatter())
    root = logging.getLogger("tandem")
    root.handlers[:] = [handler]
    root.setLevel(level.upper())
    root.propagate = False


def uvicorn_log_config(level: str = "info") -> dict:
    """logging.config for uvicorn: its own loggers (uvicorn, uvicorn.error, uvicorn.access),
    tandem's and the root's, all as JSON lines on stdout."""
    level = level.upper()
    json_out = {"handlers": ["json"], "level": level, "propagate": False}
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"json": {"()": "service.observability.JsonFormatter"}},
        "handlers": {
            "json": {
                "class": "logging.StreamHandler",
                "formatter": "json",
                "stream": "ext://sys.stdout",
            }
        },
        "loggers": {
            "uvicorn": json_out,
            "uvicorn.error": {"level": level},
            "uvicorn.access": json_out,
            "tandem": json_out,
        },
        "root": {"handlers": ["json"], "level": "WARNING"},
    }
