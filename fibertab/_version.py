"""The package version, in a module of its own so that fibertab's modules can name it without
importing the package root (which loads the loader lazily): no import cycle."""

__version__ = "0.2.0"
