"""Stored jobs: POST /v1/jobs queues a plan, a background runner plans it in the jobs' own
worker pool with progress, and the store (SQLite) keeps requests and results across
restarts."""

COMPRESSION = 6  # zlib level of stored requests and results: ~1/4 of the JSON, 0.1 s per 4 MB
