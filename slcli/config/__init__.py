"""Configuration: schemas, physics checks and the one builder from config to a System."""
