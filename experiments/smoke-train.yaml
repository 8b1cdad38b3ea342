# 1-3 minutes on 2 threads: the full model on the smoke training set.
#   seereach dataset build --config experiments/smoke-train-dataset.yaml --out out/smoke-train-dataset.h5
#   seereach train --config experiments/smoke-train.yaml --out out/smoke-train
dataset: ../out/smoke-train-dataset.h5
seed: 1
threads: 2
model: {variant: full, width: 0.5}
loss: {lambda_sign: 1.0, lambda_gate: 0.5, lambda_cmd: 1.0}
optimizer: {lr: 0.003, weight_decay: 0.0001, grad_clip: 1.0, schedule: cosine, warmup_steps: 10, min_lr_fraction: 0.05}
train: {steps: 300, batch_size: 32, eval_every: 50, checkpoint_every: 100, log_every: 10}
augment: {color_jitter: 0.0, depth_noise_mm: 0.0}
