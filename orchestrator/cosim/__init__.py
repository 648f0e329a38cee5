"""The co-simulation: the lockstep master (:mod:`.master`), the columns of its log
(:mod:`.columns`), the gains the UAVs fly with (:mod:`.gains`), wall-clock pacing and the live
ground-station mirror (:mod:`.live`) and the wall time of a command's phases (:mod:`.phases`)."""
