"""Task definitions, one module per domain, in the style of ``dm_control/suite``.

Each domain module declares, as module constants, what kpbench needs to know about a robot: the
dm_control task whose dynamics and reward it uses, the joints of its ``joints`` observation, its
ground-truth keypoints, its camera and floor. ``DOMAINS`` is built from those declarations.
"""

from kpbench.tasks import cheetah, walker

DOMAINS = {module.NAME: module for module in (cheetah, walker)}
