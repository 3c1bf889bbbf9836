"""Reusable frame memory for rollouts.

An episode's frames are a few hundred MB (two 640x480 cameras and a wrist camera at 15 Hz). Fresh
memory of that size is mapped and unmapped for every rollout, and touching it the first time costs
a page fault per 4 KB: on the virtual machines we run on, as much time again as rendering the
frames. A pool hands out arrays that no episode holds any more, so the memory stays mapped.
"""

from __future__ import annotations

import sys

import numpy as np
from numpy.typing import NDArray

_CHUNK = 64  # capacities are rounded up to this many frames, so rollouts of similar length share


class FramePool:
    """(T, H, W, 3) uint8 arrays, reused once nothing refers to them."""

    def __init__(self, keep: int = 3) -> None:
        self.keep = keep  # arrays kept per frame size (an episode judged in the background holds one)
        self._bases: dict[tuple[int, int], list[NDArray[np.uint8]]] = {}

    def take(self, frames: int, height: int, width: int) -> NDArray[np.uint8]:
        """An array of ``frames`` frames, uninitialised; a view of a pooled one when one is free."""
        bases = self._bases.setdefault((height, width), [])
        for i in range(len(bases)):
            # referenced only by the list and getrefcount's argument: nothing else holds it
            if sys.getrefcount(bases[i]) <= 2:
                if len(bases[i]) < frames:
                    bases[i] = self._new(frames, height, width)
                return bases[i][:frames]
        base = self._new(frames, height, width)
        if len(bases) < self.keep:
            bases.append(base)
        return base[:frames]

    @staticmethod
    def _new(frames: int, height: int, width: int) -> NDArray[np.uint8]:
        cap = -(-frames // _CHUNK) * _CHUNK
        return np.empty((cap, height, width, 3), np.uint8)
