"""Sweeps: many full co-simulations of one scenario over a grid of keys and seeds
(docs/sweeps.md). What a sweep runs (:mod:`.spec`), its plan, validated before anything runs
(:mod:`.plan`), the engine that runs the missing points and keeps the tables (:mod:`.engine`) on
local processes or Dask (:mod:`.executors`), one point in a worker (:mod:`.worker`), the row a
run gives (:mod:`.rows`) and the sweep's figures (:mod:`.figures`)."""
