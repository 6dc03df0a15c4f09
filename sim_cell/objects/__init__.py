"""Procedural large objects and user mesh import."""
