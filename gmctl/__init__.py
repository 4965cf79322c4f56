"""gmctl: fingertip grasp planning on an evolving grasping manifold.

The system of Hang, Haustein, Li, Billard, Smith and Kragic, "On the Evolution
of Fingertip Grasping Manifolds" (ICRA 2016), for the Schunk SDH hand.
The library never configures logging; the CLI does.
"""

__version__ = "0.1.0"
