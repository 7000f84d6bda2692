"""The Hydra configuration tree, importable as ``motionlatent.conf`` (``pkg://`` search path)."""
