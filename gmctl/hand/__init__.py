"""gmctl.hand."""
