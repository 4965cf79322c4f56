"""gmctl.heuristic."""
