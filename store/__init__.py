"""Persistent Tri-Memory: SQLite as the source of truth, a Chroma collection as a rebuildable index."""
