"""Tandem's mathematics: the two-arm workcell, the paper's Jacobians and their resolvers."""
