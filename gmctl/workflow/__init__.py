"""gmctl.workflow: protocols made of the commands' library code (no click): evolve, R* at the end."""
