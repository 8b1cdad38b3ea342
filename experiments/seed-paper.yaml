# The full experiment of the seed: E1-E10 and the pre-registered rules of
# H1-H6 (plus the ablation rules of E4, E5 and E9), every learned policy
# with 3 training seeds, 500 test episodes per cell on the held-out test
# bunches and 500 on the held-out cultivar. docs/EXPERIMENTS.md gives the
# wall-time estimate and the Slurm array that shards it:
#   seereach experiment --config experiments/seed-paper.yaml --out out/seed-paper
name: seed-paper
seed: 1
threads: 2
datasets:
  boundary: {config: dataset.yaml}
  uniform: {config: dataset-uniform.yaml}
# E7: the full model on the first 78, 156, 312 and 625 scenes of each
# dataset (1,250 to 10,000 episodes per dataset, 80 % of them training).
learning_curve: {policy: full, datasets: [boundary, uniform], scene_counts: [78, 156, 312, 625]}
training: {config: train.yaml}
policies:
  # The sign-aware model over the Pareto grid: 3 widths x 4 gate strengths.
  full: {variant: full, dataset: boundary, widths: [1.0, 0.5, 2.0], seeds: [1, 2, 3], gate_scales: [1, 0, 0.5, 2]}
  no-gate: {variant: no-gate, widths: [1.0], seeds: [1, 2, 3]}
  no-sign-head: {variant: no-sign-head, widths: [1.0], seeds: [1, 2, 3]}
  regression: {variant: regression, widths: [1.0, 0.5, 2.0], seeds: [1, 2, 3], gate_scales: [1, 0, 0.5, 2], family: regression}
  uniform-sampling: {variant: full, dataset: uniform, widths: [1.0], seeds: [1, 2, 3], family: full-uniform}
  # Stand-ins for the published baselines (experiments/train-*.yaml).
  standard-edge-vla: {variant: no-sign-head, widths: [2.0], seeds: [1, 2, 3], family: standard-edge-vla}
  compact-vla: {variant: no-sign-head, widths: [0.25], seeds: [1, 2, 3], family: compact-vla}
  instruction-aware: {variant: presence, widths: [1.0], seeds: [1, 2, 3], family: instruction-aware}
  # ActiveVLA's role: the standard edge VLA stand-in plus the next-best-view planner (planner/).
  active-viewpoint: {type: active-viewpoint, variant: no-sign-head, widths: [2.0], seeds: [1, 2, 3], family: active-viewpoint}
  always-approach: {type: always-approach}
  oracle-sign: {type: oracle-sign}
  expert: {type: expert}
evaluation:
  episodes: 500
  seed: 11
  band_fraction: 0.3
  trajectories: 4
  suites:
    test: {cultivar: medium_leaf}
    heldout: {cultivar: large_leaf_dense, held_out: true}
latency:
  charge: measured
  quantum_ms: 10
  # 33.6 GFLOP/s: one core of the reference machine (docs/BENCHMARKS.md), for the Orin NX estimate.
  bench: {slow_iterations: 200, fast_iterations: 2000, host_core_peak_gflops: 33.6, orin_core_peak_gflops: 32}
  slow_sweep_ms: [0, 250, 500, 1000, 2000]
  sweep_policies: [full, no-sign-head, oracle-sign]
statistics: {bootstrap: 2000, seed: 1, confidence: 0.95}
verdicts:
  H1:
    statement: The sign head predicts s_phys on held-out bunches, in the band (accuracy >= 0.7) and outside it (>= 0.8)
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
    statement: At the two smallest dataset sizes, boundary-focused sampling beats uniform sampling
    experiment: E7
    rules:
      - {metric: success, cell: {policy: full, dataset: boundary@78}, baseline: {policy: full, dataset: uniform@78}, test: greater, value: 0}
      - {metric: success, cell: {policy: full, dataset: boundary@156}, baseline: {policy: full, dataset: uniform@156}, test: greater, value: 0}
  H5:
    statement: The exported runtime meets 1 Hz slow and 10 Hz fast here and, by estimate, on one Orin NX core
    experiment: E8
    rules:
      - {metric: slow_rate_hz, cell: {policy: full}, test: at_least, value: 1}
      - {metric: fast_rate_hz, cell: {policy: full}, test: at_least, value: 10}
      - {metric: orin_slow_latency_ms, cell: {policy: full}, test: at_most, value: 1000}
      - {metric: orin_fast_latency_ms, cell: {policy: full}, test: at_most, value: 100}
  H6:
    statement: Without retraining, success on the held-out cultivar is at most 0.1 below the test split's, overall and in the band
    experiment: E10
    rules:
      - {metric: success, cell: {policy: full, suite: heldout}, baseline: {policy: full, suite: test}, test: not_worse, value: 0.1}
      - {metric: success, subset: in_band, cell: {policy: full, suite: heldout}, baseline: {policy: full, suite: test}, test: not_worse, value: 0.1}
  G1:
    statement: Gating helps where approaching hurts (s_phys = -1 starts)
    experiment: E4
    rules:
      - {metric: success, subset: s_minus, cell: {policy: full}, baseline: {policy: no-gate}, test: greater, value: 0}
  S1:
    statement: The sign head helps where approaching hurts (s_phys = -1 starts)
    experiment: E5
    rules:
      - {metric: success, subset: s_minus, cell: {policy: full}, baseline: {policy: no-sign-head}, test: greater, value: 0}
  D1:
    statement: The sign-aware policy cuts blind less often than the standard edge VLA stand-in
    experiment: E9
    rules:
      - {metric: blind_cut, cell: {policy: full}, baseline: {policy: standard-edge-vla}, test: less, value: 0}
