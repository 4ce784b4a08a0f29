"""Shared vocabulary with no dependencies: data paths, limit flags, vectors."""
