# CI-sized experiment: the whole chain (datasets -> train -> export ->
# bench -> closed-loop cells -> report) in a few minutes on 2 cores. It checks
# the machinery and the report's structure, not the hypotheses: 20 training
# steps and 4 episodes per cell say nothing about the policies.
#   seereach experiment --config experiments/smoke.yaml --out out/experiment-smoke
name: smoke
seed: 1
threads: 2
datasets:
  boundary: {config: smoke-dataset.yaml}
  uniform: {config: smoke-dataset.yaml, set: {sampling: {strategy: uniform, boundary_fraction: 0}}}
learning_curve: {policy: full, datasets: [boundary, uniform], scene_counts: [2, 4]}
training: {config: demo-train.yaml, steps: 20}
policies:
  full: {variant: full, dataset: boundary, widths: [0.25], seeds: [1], gate_scales: [0, 1, 2]}
  # One DAgger round: full's model drives half the episodes of a rebuilt
  # boundary dataset, the replanning expert labels them, and this policy is
  # the model trained on that (docs/EXPERIMENTS.md "DAgger policies").
  full-dagger: {variant: full, dataset: boundary, widths: [0.25], seeds: [1], dagger: {dataset: boundary, fraction: 0.5}}
  # The same round trained on the rollout set and round 0's set together.
  full-dagger-agg: {variant: full, dataset: boundary, widths: [0.25], seeds: [1], dagger: {dataset: boundary, fraction: 0.5, aggregate: true}}
  no-gate: {variant: no-gate, widths: [0.25]}
  no-sign-head: {variant: no-sign-head, widths: [0.25]}
  regression: {variant: regression, widths: [0.25]}
  uniform-sampling: {variant: full, dataset: uniform, widths: [0.25], family: full-uniform}
  standard-edge-vla: {variant: no-sign-head, widths: [0.5]}
  compact-vla: {variant: no-sign-head, widths: [0.125]}
  instruction-aware: {variant: presence, widths: [0.25]}
  active-viewpoint: {type: active-viewpoint, variant: no-sign-head, widths: [0.5]}
  always-approach: {type: always-approach}
  oracle-sign: {type: oracle-sign}
  expert: {type: expert}
evaluation:
  episodes: 4
  seed: 11
  band_fraction: 0.3
  trajectories: 2
  suites:
    test: {cultivar: medium_leaf}
    heldout: {cultivar: large_leaf_dense, held_out: true}
latency:
  charge: measured
  quantum_ms: 10
  bench: {slow_iterations: 5, fast_iterations: 50, host_core_peak_gflops: 33.6}
  slow_sweep_ms: [0, 1000]
  sweep_policies: [full]
statistics: {bootstrap: 500, seed: 1, confidence: 0.95}
verdicts:
  H1:
    statement: The sign head predicts s_phys on held-out bunches, in the band and outside it
    experiment: E1
    rules:
      - {metric: sign_accuracy_offline, subset: in_band, cell: {policy: full}, test: at_least, value: 0.7}
      - {metric: sign_accuracy_offline, subset: out_of_band, cell: {policy: full}, test: at_least, value: 0.8}
  H2:
    statement: The sign-aware policy succeeds more often than the standard edge VLA stand-in, in and outside the band
    experiment: E2
    rules:
      - {metric: success, subset: in_band, cell: {policy: full}, baseline: {policy: standard-edge-vla}, test: greater, value: 0}
      - {metric: success, subset: out_of_band, cell: {policy: full}, baseline: {policy: standard-edge-vla}, test: greater, value: 0}
  H3:
    statement: Classifying the sign beats regressing it, in the band
    experiment: E6
    rules:
      - {metric: success, subset: in_band, cell: {policy: full}, baseline: {policy: regression}, test: greater, value: 0}
  H4:
    statement: With few training episodes, boundary-focused sampling beats uniform sampling
    experiment: E7
    rules:
      - {metric: success, cell: {policy: full, dataset: boundary@2}, baseline: {policy: full, dataset: uniform@2}, test: greater, value: 0}
  H5:
    statement: The exported runtime meets 1 Hz slow and 10 Hz fast here and, by estimate, on one Orin NX core
    experiment: E8
    rules:
      - {metric: slow_rate_hz, cell: {policy: full}, test: at_least, value: 1}
      - {metric: fast_rate_hz, cell: {policy: full}, test: at_least, value: 10}
      - {metric: orin_slow_latency_ms, cell: {policy: full}, test: at_most, value: 1000}
      - {metric: orin_fast_latency_ms, cell: {policy: full}, test: at_most, value: 100}
  H6:
    statement: Without retraining, success on the held-out cultivar is at most 0.1 below the test split's
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full, suite: heldout}, baseline: {policy: full, suite: test}, test: not_worse, value: 0.1}
