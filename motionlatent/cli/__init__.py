"""Command-line entry points (Hydra). With ``scripts/``, the only place that imports Hydra.

Importing this package registers the app's structured schema (``cli/schema.py``).
"""

from motionlatent.cli.schema import AppSchema, PipelineSchema

__all__ = ["AppSchema", "PipelineSchema"]
