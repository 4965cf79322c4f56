"""gmctl.objects."""
