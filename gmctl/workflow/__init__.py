"""gmctl.workflow: protocols made of the library's layers (no click): planning many objects, evolve, R*.

Above gmctl.store, gmctl.manifold and gmctl.report; below the CLI.
"""
