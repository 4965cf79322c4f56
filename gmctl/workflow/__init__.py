"""Workflows that combine the planner, the simulation and the store (above gmctl.store, below the CLI)."""
