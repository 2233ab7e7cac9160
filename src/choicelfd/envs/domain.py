"""The obstacle-avoidance domain's actions and physical constants (paper, section III).

Everything here is plain data shared by the environment, the oracle of valid actions and the
simulated teacher, so each of them reads the same geometry.

Coordinates are the robot's position relative to the post, in millimetres: ``x`` is the distance
still ahead of the post along the walking direction (it decreases as the robot walks forward and is
negative once the robot is beside or past the post), ``y`` the lateral offset, positive to the left.
The post stands at ``(0, 0)``.

The constants are chosen from the paper's robot, Sony's QRIO (SDR-4X II), not tuned to reproduce the
paper's results. Each comment gives the unit and the physical reason for the value.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = [
    "AVOID_FAR",
    "AVOID_NEAR",
    "CLEARANCE",
    "CONTACT_X",
    "FORWARD_MARGIN",
    "IN_FRONT",
    "PASS_MARGIN",
    "POST_RADIUS",
    "ROBOT_HALF_DEPTH",
    "ROBOT_HALF_WIDTH",
    "SAFE_CLEARANCE",
    "START_X",
    "START_Y",
    "STEP",
    "WANDER_MARGIN",
    "Action",
]


class Action(IntEnum):
    """The robot's three actions; each moves it about :data:`STEP` mm (paper, section III)."""

    F = 0
    """Forward: ``x`` decreases by one step."""
    L = 1
    """Left sidestep: ``y`` increases by one step."""
    R = 2
    """Right sidestep: ``y`` decreases by one step."""


#: mm. Nominal displacement of one action. The paper: "each of which moves the robot approximately
#: 10cm in the designated direction".
STEP: float = 100.0

#: mm. Radius of the coloured post. The paper does not give it; a 10 cm diameter pole (a plastic
#: marker post of the kind used in robot soccer labs) is the size that a small humanoid's camera
#: segments reliably from 1.5 m and that Fig. 1 suggests next to a 58 cm tall robot.
POST_RADIUS: float = 50.0

#: mm. Half of QRIO's body width with its arms at its sides (the SDR-4X II is about 270 mm wide).
#: A robot closer than this plus the post's radius, sideways, touches the post.
ROBOT_HALF_WIDTH: float = 135.0

#: mm. Half of QRIO's body depth (about 190 mm front to back): its reach along the walking
#: direction.
ROBOT_HALF_DEPTH: float = 95.0

#: mm. Lateral distance between the robot's centre and the post's centre below which the robot's
#: body overlaps the post: post radius plus half the robot's width.
CLEARANCE: float = POST_RADIUS + ROBOT_HALF_WIDTH

#: mm. Distance along the walking direction within which the body overlaps the post (post radius
#: plus half the robot's depth). With ``|x| < CONTACT_X`` and ``|y| < CLEARANCE`` the robot
#: collides; with ``x < -CONTACT_X`` it is past the post.
CONTACT_X: float = POST_RADIUS + ROBOT_HALF_DEPTH

#: mm. Extra lateral margin a sensible teacher keeps when passing. Each remaining forward step
#: drifts sideways by about 10 mm (the default actuation noise); from the end of the avoidance to
#: past the post takes about 6 steps, a drift of about 25 mm standard deviation: two of those.
PASS_MARGIN: float = 50.0

#: mm. Lateral offset at which the robot counts as clear of the post: clearance plus pass margin.
#: From ``y = 0`` it takes three sidesteps to get there, from half a step off centre, two.
SAFE_CLEARANCE: float = CLEARANCE + PASS_MARGIN

#: mm. How far past ``SAFE_CLEARANCE`` a lenient teacher lets the robot wander sideways before
#: correcting it: one step. An extra 10 cm sidestep once clear of the post is harmless and a person
#: watching would let it pass; a robot that keeps walking sideways is corrected (ALGORITHM.md,
#: section 7: the lenient teacher corrects "wandering far past clearance", not every deviation).
WANDER_MARGIN: float = STEP

#: mm. Forward margin kept when stepping towards the post before being clear: a forward step is only
#: safe if it ends at least this far outside the contact zone. Half a step covers three standard
#: deviations of the step-length noise (10 mm) with room to spare for the robot's sway.
FORWARD_MARGIN: float = 50.0

#: mm. Nearest distance ahead of the post at which the teacher may still start avoiding. The paper
#: (section IV-C): "Should avoidance actions be initiated at a distance of 1 meter, 0.5 meters, or
#: somewhere in between?" Closer than this, sidestepping is required.
AVOID_NEAR: float = 500.0

#: mm. Farthest distance ahead at which the teacher may start avoiding (the paper's 1 m). Farther
#: than this, only Forward is valid.
AVOID_FAR: float = 1000.0

#: mm. Half-width of "directly in front of the post": a teacher picks left or right at random when
#: the robot is less than half a step off centre, since neither way is then shorter by a step.
IN_FRONT: float = STEP / 2

#: mm, (low, high). Range of the starting distance ahead of the post, ALGORITHM.md section 7: far
#: enough that the robot walks 2-6 steps before the avoidance band begins.
START_X: tuple[float, float] = (1200.0, 1600.0)

#: mm, (low, high). Range of the starting lateral offset: the robot is placed "in front of" the
#: post, within :data:`IN_FRONT`, as a person would set it down by eye.
START_Y: tuple[float, float] = (-IN_FRONT, IN_FRONT)
