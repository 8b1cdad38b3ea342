# One DAgger round inside the experiment runner (docs/EXPERIMENTS.md "DAgger
# policies"), at the smoke training recipe's scale: five training seeds of
#   full          the smoke recipe on medium_leaf (round 0, recipe B of docs/trainer.md),
#   full-two      the same on small_leaf_sparse + medium_leaf, expert only (E2c),
#   full-dagger   round 1: each seed's full model drives half the episodes of
#                 the two-cultivar set, the replanning expert labels them (R2),
#   full-dagger-agg  the same round trained on that set and round 0's together
#                 (DAgger's aggregation),
# against always-approach and the oracle, on the test bunches of medium_leaf
# and on the held-out large_leaf_dense. About 25 minutes on 2 cores:
#   seereach experiment --config experiments/dagger.yaml --out out/dagger
name: dagger
seed: 1
threads: 2
datasets:
  medium: {config: smoke-train-dataset.yaml}
  two-cultivars: {config: smoke-train-rollout-dataset.yaml, set: {rollout: null}}
training: {config: smoke-train.yaml}
policies:
  full: {variant: full, dataset: medium, widths: [0.5], seeds: [1, 2, 3, 4, 5]}
  full-two: {variant: full, dataset: two-cultivars, widths: [0.5], seeds: [1, 2, 3, 4, 5], family: full-two-cultivars}
  full-dagger: {variant: full, dataset: medium, widths: [0.5], seeds: [1, 2, 3, 4, 5], family: full-dagger, dagger: {dataset: two-cultivars, fraction: 0.5}}
  full-dagger-agg: {variant: full, dataset: medium, widths: [0.5], seeds: [1, 2, 3, 4, 5], family: full-dagger-agg, dagger: {dataset: two-cultivars, fraction: 0.5, aggregate: true}}
  always-approach: {type: always-approach}
  oracle-sign: {type: oracle-sign}
  expert: {type: expert}
evaluation:
  episodes: 400
  seed: 11
  band_fraction: 0.3
  split_dataset: two-cultivars
  trajectories: 2
  suites:
    test: {cultivar: medium_leaf}
    heldout: {cultivar: large_leaf_dense, held_out: true}
latency:
  charge: measured
  quantum_ms: 10
  bench: {slow_iterations: 50, fast_iterations: 500, host_core_peak_gflops: 33.6}
statistics: {bootstrap: 2000, seed: 1, confidence: 0.95}
verdicts:
  R1:
    statement: One DAgger round lifts the learned policy above always-approach on the held-out cultivar
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full-dagger, suite: heldout}, baseline: {policy: always-approach, suite: heldout}, test: greater, value: 0}
  R2:
    statement: The DAgger round beats its round-0 model on the held-out cultivar
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full-dagger, suite: heldout}, baseline: {policy: full, suite: heldout}, test: greater, value: 0}
  R3:
    statement: The rollouts, not only the second cultivar, make the difference on the held-out cultivar
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full-dagger, suite: heldout}, baseline: {policy: full-two, suite: heldout}, test: greater, value: 0}
  R4:
    statement: On the training cultivar's test bunches the DAgger policy is no more than 0.05 below always-approach
    experiment: E2
    rules:
      - {metric: success, cell: {policy: full-dagger}, baseline: {policy: always-approach}, test: not_worse, value: 0.05}
  R5:
    statement: The aggregated DAgger round lifts the learned policy above always-approach on the held-out cultivar
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full-dagger-agg, suite: heldout}, baseline: {policy: always-approach, suite: heldout}, test: greater, value: 0}
  R6:
    statement: Aggregating round 0's data is no worse than the rollout set alone on the held-out cultivar (margin 0.05)
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full-dagger-agg, suite: heldout}, baseline: {policy: full-dagger, suite: heldout}, test: not_worse, value: 0.05}
