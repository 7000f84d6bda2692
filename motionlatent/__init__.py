"""motionlatent: latent spaces of movement classes and modulated control policies.

Bitzer, Havoutis & Vijayakumar (SAB 2008), reproduced and extended: inverse kinematics of
task-space demonstrations, a GPLVM latent space, DMPs in that space, modulation, and the
map back to joint and task space.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
