"""
``lqrfl score``: a robustness score per controller, as double_pendulum's leaderboard has.

A score file (YAML, ``config/score/default.yaml``) names the arm (a scenario of
``config/scenarios.yaml``, by default ``real_motors``), the references, the success
criterion and six categories of perturbation, each a grid of levels in its own unit:
model inaccuracy (one arm parameter at a time, the controller keeping the nominal model),
velocity noise, torque noise, torque response (the drive's time constant), time delay and
torque pulses. Every level runs on every reference; the noisy categories repeat each level
with other seeds, and a level passes if more than half of its repetitions succeed. A
category's score is the share of its levels passed, the overall score their mean.

The rollouts of one controller and reference, every category's, run as one batch of the
batched loop (``core/sim/batch.py``). A rollout's seed is drawn from the file's seed and
its category, parameter, level and repetition alone, so every controller sees the same
noise and pulses, and the numbers do not depend on the workers.

The modules, one job each: ``config`` (the score file), ``levels`` (what a level changes
in a rollout), ``run`` (the batches, on local workers), ``scores`` (the pass rule and the
scores), ``realtime`` (one delay level measured through the node suite), ``report``
(``report.md``, ``results.json``, the plots) and ``errors`` (what a bad file raises).
"""
