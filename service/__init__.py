"""Tandem's HTTP service: a thin FastAPI layer over solver/."""
