"""Reversible-jump moves: each proposes, only the sampler accepts or rejects."""

from erti.inference.moves.base import Move, Proposal
from erti.inference.moves.birth_death import BirthDeath
from erti.inference.moves.ceiling import CeilingMove
from erti.inference.moves.dilate_erode import DilateErode
from erti.inference.moves.mark import Mark
from erti.inference.moves.shift import Shift

__all__ = ["BirthDeath", "CeilingMove", "DilateErode", "Mark", "Move", "Proposal", "Shift"]
