"""Tools for working on the project itself (not used by any stage)."""
