"""Example environments you can copy; importable as ``examples.<module>`` from the repo root."""
