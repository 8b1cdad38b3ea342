# About 2-3 minutes on 1 thread: the full model on the smoke training set.
#   seereach dataset build --config experiments/smoke-train-dataset.yaml --out out/smoke-train-dataset.h5
#   seereach train --config experiments/smoke-train.yaml --out out/smoke-train
# The sign head needs ~1000 steps to leave the class prior (docs/trainer.md
# "Smoke train"); lambda_sign 3, weight decay and augmentation keep it from
# memorising the few hundred hidden-target ticks of the train split.
dataset: ../out/smoke-train-dataset.h5
seed: 1
# One intra-op thread: on a loaded 2-core machine two libtorch threads ran
# ~20x slower than one (docs/BENCHMARKS.md "Trainer").
threads: 1
model: {variant: full, width: 0.5}
loss: {lambda_sign: 3.0, lambda_gate: 0.5, lambda_cmd: 1.0}
optimizer: {lr: 0.003, weight_decay: 0.05, grad_clip: 1.0, schedule: cosine, warmup_steps: 10, min_lr_fraction: 0.05}
train: {steps: 2500, batch_size: 32, eval_every: 250, checkpoint_every: 500, log_every: 50}
augment: {color_jitter: 0.1, depth_noise_mm: 5.0}
