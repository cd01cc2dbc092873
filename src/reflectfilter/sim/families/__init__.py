"""Scene families: scenes drawn at random from a seed, for evaluation on scenes nobody tuned to.

>>> from reflectfilter.sim.families import draw, family_names
>>> family_names()
['mirrors', 'clear-glass', 'reflective-glass', 'glass-front', 'no-reflector']
>>> a, b = draw("mirrors", 7), draw("mirrors", 7)
>>> bool((a.scene.center == b.scene.center).all())
True

Each family is a function of a ``numpy.random.default_rng(seed)`` generator: the same seed
gives the same scene, sensor and pose. Every family draws the sensor pose's yaw at random (off
the room's axes) and, where it fits, the sensor too: the rotating Hokuyo UTM-30LX-EW (2 in 3)
or the spinning QT64 (1 in 3); the glass front is always seen by the QT64. Materials vary
(diffuse reflectivity 0.1–0.9), and the glass of every family reflects (Schlick, from its R0)
and transmits.
"""

from reflectfilter.sim.families.base import FamilyScene
from reflectfilter.sim.families.registry import FAMILIES, draw, family_names

__all__ = ["FAMILIES", "FamilyScene", "draw", "family_names"]
