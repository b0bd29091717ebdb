"""
Monte Carlo robustness campaigns: every controller on N arms that differ from the model.

A campaign file (YAML, ``config/robustness/default.yaml``) names the scenarios and the
controllers (as an experiment file does), the uncertain parameters with their
distributions, and what counts as a success. The controllers are designed on the model
arm and the references planned on it; each sample is a real arm drawn around it, with
its own payload, measurement noise and torque pulse.

Sample ``i`` of seed ``s`` is drawn by generators seeded with ``(s, i, parameter)`` alone,
so it is the same arm whatever the number of samples, the chunking or the workers, and
every controller and scenario sees the same N arms (common random numbers). The samples
run in chunks of fixed size through the batched loop (``core/sim/batch.py``), on this
machine's cores or on a Dask cluster; a chunk's numbers depend only on its inputs, so the
campaign's numbers do not depend on where it ran. ``replay.replay`` runs one sample through
the scalar ``simulate`` beside the batched loop.

The modules, one job each: ``parameters`` (what may be uncertain), ``distributions`` (how
one parameter is drawn), ``campaign`` (the campaign file), ``sampling`` (sample ``i``),
``metrics`` (per-sample metrics), ``chunks`` (planning and running the chunks, on local
workers or Dask), ``summary`` (the statistics per scenario and controller), ``conditions`` (by
stratum of a sampled parameter, and paired comparisons), ``replay`` and ``report`` (the
written outputs).
"""
