# The reduced-scale run of docs/trainer.md "Full-size run": the default
# dataset (experiments/dataset.yaml, 96x96) at width 0.5 and 1 500 steps of
# 32 with the smoke train's loss weights and regularisation, about 10 minutes
# per variant on one thread of the loaded 2-core VM. The other variants: the same file with
# model.variant changed (no-gate, no-sign-head, regression, presence).
#   seereach dataset build --config experiments/dataset.yaml --out out/dataset.h5
#   seereach train --config experiments/train-reduced.yaml --out out/train-reduced-full
dataset: ../out/dataset.h5
seed: 1
threads: 1
model: {variant: full, width: 0.5}
loss: {lambda_sign: 3.0, lambda_gate: 0.5, lambda_cmd: 1.0}
optimizer: {lr: 0.003, weight_decay: 0.05, grad_clip: 1.0, schedule: cosine, warmup_steps: 10, min_lr_fraction: 0.05}
train: {steps: 1500, batch_size: 32, eval_every: 250, checkpoint_every: 500, log_every: 50}
augment: {color_jitter: 0.1, depth_noise_mm: 5.0}
