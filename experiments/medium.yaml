# The medium-scale run of docs/EXPERIMENTS.md "Results": the smoke training
# recipe (experiments/smoke-train.yaml: 2 500 steps of batch 32 on 48x48,
# 20 s episodes) on 192 scenes per dataset, 3 training seeds per learned
# policy (1 for the compact and instruction-aware stand-ins), 100 episodes
# per cell: what fits in about an hour on an idle 2-core machine. A scale
# for checking the method, not for settling the hypotheses.
#   seereach experiment --config experiments/medium.yaml --out out/experiment-medium
name: medium
seed: 1
threads: 2
datasets:
  boundary: {config: smoke-train-dataset.yaml}
  uniform: {config: smoke-train-dataset.yaml, set: {sampling: {strategy: uniform, boundary_fraction: 0}}}
learning_curve: {policy: full, datasets: [boundary, uniform], scene_counts: [48, 192]}
training: {config: smoke-train.yaml, set: {train: {eval_every: 500, checkpoint_every: 2500}}}
policies:
  full: {variant: full, dataset: boundary, widths: [0.25, 0.5], seeds: [1, 2, 3], gate_scales: [1, 0, 2]}
  no-gate: {variant: no-gate, widths: [0.25], seeds: [1, 2, 3]}
  no-sign-head: {variant: no-sign-head, widths: [0.25], seeds: [1, 2, 3]}
  regression: {variant: regression, widths: [0.25], seeds: [1, 2, 3]}
  uniform-sampling: {variant: full, dataset: uniform, widths: [0.25], seeds: [1, 2, 3], family: full-uniform}
  standard-edge-vla: {variant: no-sign-head, widths: [0.5], seeds: [1, 2, 3]}
  compact-vla: {variant: no-sign-head, widths: [0.125], seeds: [1]}
  instruction-aware: {variant: presence, widths: [0.25], seeds: [1]}
  active-viewpoint: {type: active-viewpoint, variant: no-sign-head, widths: [0.5], seeds: [1, 2, 3], family: active-viewpoint}
  always-approach: {type: always-approach}
  oracle-sign: {type: oracle-sign}
  expert: {type: expert}
evaluation:
  episodes: 100
  seed: 11
  band_fraction: 0.3
  trajectories: 2
  suites:
    test: {cultivar: medium_leaf}
    heldout: {cultivar: large_leaf_dense, held_out: true}
latency:
  charge: measured
  quantum_ms: 10
  bench: {slow_iterations: 50, fast_iterations: 500, host_core_peak_gflops: 33.6, orin_core_peak_gflops: 32}
  slow_sweep_ms: [0, 1000]
  sweep_policies: [full]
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
    statement: At the smallest dataset size, boundary-focused sampling beats uniform sampling
    experiment: E7
    rules:
      - {metric: success, cell: {policy: full, dataset: boundary@48}, baseline: {policy: full, dataset: uniform@48}, test: greater, value: 0}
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
