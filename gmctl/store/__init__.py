"""gmctl.store."""
