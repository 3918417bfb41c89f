"""The package version (one place; apf_ocp.__version__ re-exports it)."""
__version__ = "0.1.0"
