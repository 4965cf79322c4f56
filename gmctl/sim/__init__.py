"""gmctl.sim."""
