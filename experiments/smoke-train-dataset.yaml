# The smoke training set: the smoke dataset's settings over 192 scenes
# (1 536 episodes, ~7 500 slow ticks at 48x48, ~30-60 s to build on 2
# threads): ~600 train ticks whose target is hidden (helps or hurts), enough
# for a smoke train's sign head to generalise (docs/trainer.md).
#   seereach dataset build --config experiments/smoke-train-dataset.yaml --out out/smoke-train-dataset.h5
name: smoke-train-dataset
seed: 7
cultivars: [medium_leaf]
scenes: {first_seed: 100, count: 192}
episodes: {bunches_per_scene: 4, per_bunch: 2}
sampling: {strategy: boundary, boundary_fraction: 0.6, band_eps: 0.1}
sign_source: truth
observation: {width: 48, height: 48}
rates: {tick_hz: 10, slow_hz: 2}
action_chunk: 5
max_episode_s: 20
expert_budget_s: 15
splits: {train: 0.6, valid: 0.2, test: 0.2}
storage: {gzip_level: 4, frames_per_chunk: 8}
