"""The package version (its own module so that the lowest layers can name it)."""

__version__ = "0.1.0"
