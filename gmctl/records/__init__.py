"""gmctl.records: records made elsewhere turned into what the store keeps.

``importing``: experience records (``gmctl.experience/1``, and gmctl's own grasp and outcome
records) checked and completed (grasp code by forward kinematics, r, mesh hash) into an
:class:`gmctl.store.ExperienceBatch`. It sits above the store (which holds arrays and knows
nothing of the hand) and beside the heuristics: it needs the hand, the objects and the grasp code.
"""
