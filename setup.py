"""Package list for setuptools (everything else is in pyproject.toml).

``conf/`` and ``urdf/`` stay at the repository root, where users read and edit them, and
ship inside the wheel as the packages ``motionlatent.conf`` and ``motionlatent.urdf``
(``package-dir`` in pyproject.toml). pyproject's ``packages.find`` only finds folders under
their import path, so the mapped two are added to what it would find.
"""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["motionlatent*"]) + ["motionlatent.conf",
                                                            "motionlatent.urdf"])
