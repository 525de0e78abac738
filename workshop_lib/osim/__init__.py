"""The OpenSim wrist model (needs ``opensim``, requirements-msk.txt): the model posed at a
task's angles (:mod:`.geometry`, its checked grid :mod:`.grid`, all moment arms in one solve
:mod:`.moment_arms`), the moment arms' slopes for the exact stiffness (:mod:`.slopes`), its
own Millard muscles (:mod:`.muscles`) and ``msk``, a team's recording rebuilt into the nine
Input_data files (:mod:`.msk`).

``opensim`` is imported only inside the functions that pose a model, so these modules import
without it. Data flows data → model → osim: ``msk`` checks the angle it writes against the
EMG with the model's envelopes.
"""
