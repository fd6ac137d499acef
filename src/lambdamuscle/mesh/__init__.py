"""Meshes: the in-memory mesh description, generators, readers, quality checks, sets, fibres."""
