# Uniform-start training dataset (ablation): 10,000 expert episodes over two cultivars,
# uniform starts, the large-leaf dense cultivar held out for transfer.
#   seereach dataset build --config experiments/dataset-uniform.yaml --out out/dataset-uniform.h5
# The ablation of experiments/dataset.yaml: the same scenes and size, uniform starts.
name: dataset-uniform
seed: 1
cultivars: [medium_leaf, large_leaf_dense]
scenes: {first_seed: 1000, count: 625}
episodes: {bunches_per_scene: 4, per_bunch: 2}
sampling: {strategy: uniform, boundary_fraction: 0, band_eps: 0.1}
sign_source: truth
observation: {width: 96, height: 96}
rates: {tick_hz: 10, slow_hz: 2}
action_chunk: 5
max_episode_s: 30
expert_budget_s: 20
splits: {train: 0.8, valid: 0.1, test: 0.1, held_out_cultivar: large_leaf_dense}
storage: {gzip_level: 4, frames_per_chunk: 8}
