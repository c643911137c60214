"""Alembic migrations of the job store (service.jobs.database runs them at start-up)."""
