"""gmctl.report."""
