"""deploy package of a3c2."""
