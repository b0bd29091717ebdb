"""
Standard normal draws of N independent streams, one generator each, drawn in blocks.

A loop that needs a few normals per step from each of N generators would pay one generator
call per stream and step; drawing a block of steps at once gives the same numbers (a
generator's normal stream does not depend on how it is split into calls) for one call per
block.
"""

import numpy as np

#: Steps drawn at once per stream.
BLOCK = 256


class NormalStreams:
    """``width`` standard normals per step from each of ``generators``."""

    def __init__(self, generators, width, block=BLOCK):
        self.generators, self.width, self.size = list(generators), int(width), int(block)
        self.block, self.position = None, self.size

    def __call__(self):
        """Return the next step's draws, shape ``(width, N)``."""
        if self.position == self.size:
            self.block = np.stack([generator.standard_normal((self.size, self.width))
                                   for generator in self.generators], axis=2)
            self.position = 0
        draw = self.block[self.position]
        self.position += 1
        return draw
