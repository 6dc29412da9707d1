"""parameter_server package of a3c2."""
