"""Terrain surfaces and the terrain-following reference."""
