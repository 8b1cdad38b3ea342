# Ablation: the full model on the uniform-start dataset of the same scenes and size.
#   seereach dataset build --config experiments/dataset-uniform.yaml --out out/dataset-uniform.h5
#   seereach train --config experiments/train-uniform-sampling.yaml --out out/train-uniform-sampling
dataset: ../out/dataset-uniform.h5
seed: 1
threads: 2
model: {variant: full, width: 1.0}
loss: {lambda_sign: 1.0, lambda_gate: 0.5, lambda_cmd: 1.0}
optimizer: {lr: 0.002, weight_decay: 0.0001, grad_clip: 1.0, schedule: cosine, warmup_steps: 200, min_lr_fraction: 0.05}
train: {steps: 20000, batch_size: 64, eval_every: 500, checkpoint_every: 1000, log_every: 50, early_stopping_patience: 10}
augment: {color_jitter: 0.1, depth_noise_mm: 5.0}
