"""The package's version, in a module of its own so that any layer can name it (the MCAP header
does) without importing the package's face, which reaches up into the outputs."""

__version__ = "0.1.0"
