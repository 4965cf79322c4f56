"""gmctl.records: the one home of gmctl's records (parse, validate against the shipped schema, write).

- ``contacts``: contact records (``gmctl.contacts/1``, and grasp and outcome records read as
  contacts) parsed into arrays for ``gmctl quality`` and ``gmctl ik``.
- ``grasp``: grasp records (``gmctl.grasp/1``; outcomes read as grasps) parsed for execution,
  rendering and export (``joints_and_pose``, ``planned_grasp`` -> ``PlannedGrasp``).
- ``outcome``: ``Outcome`` (what execution returns) written as ``gmctl.outcome/1``, and
  ``experience_arrays`` (successful outcomes as a store experience batch's arrays).
- ``importing``: experience records (``gmctl.experience/1``, and gmctl's own grasp and outcome
  records) checked and completed (grasp code by forward kinematics, r, mesh hash) into an
  :class:`gmctl.store.ExperienceBatch`.

The package sits above the store, the hand, the objects and the grasp code, and below sim and
the planner, which read and write records through it.
"""
