"""Ready-made numerical experiments behind the command-line tools."""
