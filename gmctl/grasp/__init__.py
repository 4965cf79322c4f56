"""gmctl.grasp."""
