# A few dozen expert episodes, seconds to build:
#   seereach dataset build --config experiments/smoke-dataset.yaml --out out/smoke-dataset.h5
name: smoke-dataset
seed: 7
cultivars: [medium_leaf]
scenes: {first_seed: 100, count: 4}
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
