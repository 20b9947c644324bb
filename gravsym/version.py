"""The package version, stated in every generated file (its own module, so that every stage
can import it without importing the package facade)."""

__version__ = "0.1.0"
