# The smoke recipe on the rollout set (experiments/smoke-train-rollout-dataset.yaml,
# whose header lists the commands); docs/trainer.md "Rollout episodes (DAgger)".
dataset: ../out/smoke-train-rollout-dataset.h5
seed: 1
# One intra-op thread: on a loaded 2-core machine two libtorch threads ran
# ~20x slower than one (docs/BENCHMARKS.md "Trainer").
threads: 1
model: {variant: full, width: 0.5}
loss: {lambda_sign: 3.0, lambda_gate: 0.5, lambda_cmd: 1.0}
optimizer: {lr: 0.003, weight_decay: 0.05, grad_clip: 1.0, schedule: cosine, warmup_steps: 10, min_lr_fraction: 0.05}
train: {steps: 2500, batch_size: 32, eval_every: 250, checkpoint_every: 500, log_every: 50}
augment: {color_jitter: 0.1, depth_noise_mm: 5.0}
