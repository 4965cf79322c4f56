"""gmctl.planner."""
