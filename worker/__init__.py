"""worker package of a3c2."""
