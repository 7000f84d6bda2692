"""The shipped robot descriptions, importable as ``motionlatent.urdf``."""
