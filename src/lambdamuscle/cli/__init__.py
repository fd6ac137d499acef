"""The ``lambdamuscle`` command line."""
