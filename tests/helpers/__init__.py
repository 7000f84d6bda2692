"""Shared test helpers: independent reference implementations the tests compare against.

================================  ==========================================================
``helpers.kinematics_reference``  closed-form FK/IK of the planar arm and the PUMA-560
``helpers.mocap_reference``       a synthetic BVH take and a reference FK of its skeleton
``helpers.stats``                 nMSE and Spearman written out with numpy
``helpers.writer_cases``          every library writer as a case for the fault-injection tests
================================  ==========================================================

``tests/conftest.py`` puts ``tests/`` on ``sys.path`` (pytest's rootdir conftest), so any
test imports them as ``from helpers.<module> import ...``.
"""
