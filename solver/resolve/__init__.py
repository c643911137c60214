"""Resolvers of the per-step task stack: the paper's pseudo-inverse chain, the HQP."""
