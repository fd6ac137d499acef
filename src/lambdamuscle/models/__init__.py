"""Ready-built models: the Badin face (GIPSA-lab), the built-in lips model."""
