"""pinwalk: momentum-based stability control of walking bipeds.

Reference implementation of M. Ghobadi Shahreza, *Stability Control of Walking Biped Robots
based on Total Momentum*, M.Sc. thesis, Isfahan University of Technology, 2012, carried onto a
Pinocchio multibody robot.

Conventions: thesis axes are X forward, Y up; code uses x forward, **z up** (thesis ``y`` is code
``z``), pitch about y. The thesis's ``z`` (CoP, a horizontal coordinate) keeps its name ``z`` only
inside :mod:`pinwalk.lipm`, where no vertical axis appears. SI units throughout.
"""

__version__ = "0.1.0"
