"""Reversible-jump moves: each proposes, only the sampler accepts or rejects.

Importing this package registers the built-in moves in :data:`MOVES` (name -> class).
The sampler lists them in the order of the settings' ``move_weights``.
"""

from erti.inference.moves.base import MOVES, KernelMove, Move, Proposal
from erti.inference.moves.birth_death import BirthDeath
from erti.inference.moves.ceiling import CeilingMove
from erti.inference.moves.ceiling_joint import CeilingJoint
from erti.inference.moves.dilate_erode import DilateErode
from erti.inference.moves.group_mark import GroupMark
from erti.inference.moves.mark import Mark
from erti.inference.moves.relocate import Relocate
from erti.inference.moves.shift import Shift
from erti.inference.moves.tempered_wedge import TemperedWedge
from erti.inference.moves.turn import Turn
from erti.inference.moves.twin import Twin

__all__ = [
    "MOVES",
    "BirthDeath",
    "CeilingJoint",
    "CeilingMove",
    "DilateErode",
    "GroupMark",
    "KernelMove",
    "Mark",
    "Move",
    "Proposal",
    "Relocate",
    "Shift",
    "TemperedWedge",
    "Turn",
    "Twin",
]
