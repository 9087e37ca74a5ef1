"""Typed tool functions over the memory: resolve the object, call the core query, return the model."""
