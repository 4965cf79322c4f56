"""gmctl.cli."""
