"""Data: motion capture (BVH) files, people as robots, and punches.

Notation and units:

====================  ==================================================================
``T``                 frames of a take or movement; ``frame_time`` seconds apart
``C``                 BVH channels (motion columns), ``"<joint>.<channel>"``
``J``                 BVH joints, in file order
``q``                 (..., T, dof) joint vector of a skeleton: radians and metres
``Y``                 (T, D) representation of a movement: the moving channels, radians
                      for rotations, metres for the root translation
BVH ``motion``        (T, C): rotations in radians (unwrapped), positions in file units
``units_to_metres``   metres per file unit (guessed from the skeleton's size by default)
====================  ==================================================================

Frame ranges are half-open ``(start, end)`` indices into a take's frames.

Captures (``captures``): the CMU boxing excerpt ships with the package
(``shipped_mocap()``); ``mocap_file(name)`` finds a capture in a folder,
``$MOTIONLATENT_MOCAP_DIR`` or the shipped ones; ``fetch_cmu(subject, trial)`` downloads
public CMU trials into a checksummed cache.
"""

from __future__ import annotations

from motionlatent.data.bvh import BVH, BVHJoint, format_bvh, parse_bvh, read_bvh, write_bvh
from motionlatent.data.captures import (
    MOCAP_DIR_ENV,
    fetch_cmu,
    mocap_dir,
    mocap_file,
    shipped_mocap,
)
from motionlatent.data.punches import (
    Punch,
    PunchDetector,
    PunchSet,
    align_turns,
    load_punches,
    select_punches,
)
from motionlatent.data.skeleton import Skeleton, find_hand, guess_units_to_metres

__all__ = [
    "MOCAP_DIR_ENV",
    "BVH",
    "BVHJoint",
    "Punch",
    "PunchDetector",
    "PunchSet",
    "Skeleton",
    "align_turns",
    "fetch_cmu",
    "find_hand",
    "format_bvh",
    "guess_units_to_metres",
    "load_punches",
    "mocap_dir",
    "mocap_file",
    "parse_bvh",
    "read_bvh",
    "select_punches",
    "shipped_mocap",
    "write_bvh",
]
