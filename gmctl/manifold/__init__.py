"""gmctl.manifold."""
