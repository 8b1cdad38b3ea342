# `make demo`'s training step: the full model, briefly (about half a minute
# on 2 threads), on the smoke dataset the demo builds; it shows the chain
# dataset -> train -> export -> closed-loop episodes, not a useful policy.
#   seereach train --config experiments/demo-train.yaml --dataset out/demo/dataset.h5 --out out/demo/train
dataset: ../out/demo/dataset.h5
seed: 1
threads: 2
model: {variant: full, width: 0.25}
loss: {lambda_sign: 1.0, lambda_gate: 0.5, lambda_cmd: 1.0}
optimizer: {lr: 0.003, weight_decay: 0.0001, grad_clip: 1.0, schedule: cosine, warmup_steps: 5, min_lr_fraction: 0.05}
train: {steps: 40, batch_size: 16, eval_every: 20, checkpoint_every: 20, log_every: 10}
augment: {color_jitter: 0.0, depth_noise_mm: 0.0}
