"""vcsim's version (one place: the package, its outputs' marks, its reports)."""

__version__ = "0.1.0"
