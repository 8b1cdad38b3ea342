# DAgger round 1 on the smoke training set: the smoke set's scenes for both
# training cultivars (large_leaf_dense stays held out), half of the episodes
# rollouts of the smoke model (it drives, the replanning expert labels), at
# the harvest simulator's 40 s episode limit (the expert answers skip near
# the limit, so the limit the data are labelled at is the one the policy
# learns). 3 072 episodes, ~45 s on 2 threads. Measured in docs/trainer.md
# "Rollout episodes (DAgger)" (recipe R2).
#   seereach dataset build --config experiments/smoke-train-dataset.yaml --out out/smoke-train-dataset.h5
#   seereach train --config experiments/smoke-train.yaml --out out/smoke-train
#   seereach export model out/smoke-train --format native --out out/smoke-train/model
#   seereach dataset build --config experiments/smoke-train-rollout-dataset.yaml --out out/smoke-train-rollout-dataset.h5
#   seereach train --config experiments/smoke-train-rollout.yaml --out out/smoke-train-rollout
name: smoke-train-rollout-dataset
seed: 7
cultivars: [small_leaf_sparse, medium_leaf]
scenes: {first_seed: 100, count: 192}
episodes: {bunches_per_scene: 4, per_bunch: 2}
sampling: {strategy: boundary, boundary_fraction: 0.6, band_eps: 0.1}
sign_source: truth
observation: {width: 48, height: 48}
rates: {tick_hz: 10, slow_hz: 2}
action_chunk: 5
max_episode_s: 40
expert_budget_s: 15
splits: {train: 0.6, valid: 0.2, test: 0.2}
storage: {gzip_level: 4, frames_per_chunk: 8}
rollout: {policy: ../out/smoke-train/model/model.srm, fraction: 0.5}
