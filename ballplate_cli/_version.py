"""The package version, in a module of its own so that any module can read it without importing
the package root (whose names come lazily from :mod:`ballplate_cli.api`, the top layer)."""

__version__ = "0.1.0"
