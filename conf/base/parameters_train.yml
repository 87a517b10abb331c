# Trajectory encoder training (docs/encoder.md). Paper values (docs/method.md §3) as defaults, except
# where docs/encoder.md names a deviation and its measured reason (normalisation, mask channel, and
# the training recipe that lets the model beat linear interpolation: marked "paper:" below);
# --env=paper restores the paper's. Override any of them with
# kedro run --params=train.max_epochs=2,train.model.d_model=32
train:
  seed: 42
  max_epochs: 60            # paper: 37
  batch_size: 64            # paper: 256
  learning_rate: 2.0e-3     # Adam, peak of the schedule; paper: 5.011e-4
  lr_schedule: cosine       # cosine: linear warm-up, then cosine decay; paper: constant
  warmup_steps: 100         # optimiser steps of linear warm-up (cosine only)
  min_lr_ratio: 0.1         # the cosine ends at learning_rate * min_lr_ratio
  l2_output: 0.0            # L2 on the output layer's weight; paper: 0.05 (on raw units)
  grad_clip: 4.0            # max gradient norm; 0 = no clipping
  patience: 0               # early stopping on the validation loss; 0 = off (run the schedule out, keep the best); paper: 10
  min_delta: 0.0
  loss: masked              # masked: hidden values only (Zerveas); all: every non-padded value (paper)
  device: auto              # auto: CUDA when present, else CPU
  num_threads: null         # torch CPU threads; null = torch's default (OMP_NUM_THREADS, else the cores this process may use)
  deterministic: true       # torch.use_deterministic_algorithms during training
  precision: float32        # float32 | bfloat16 (autocast; faster on CPUs with AMX and on GPUs)
  progress: true            # per epoch with train and validation loss: a tqdm bar on a terminal, else a log line every 30 s

  masking:
    distribution: bernoulli # bernoulli (paper) | geometric (Zerveas)
    mode: concurrent        # concurrent: all features of a step (paper) | separate: per feature
    ratio: 0.1              # r, share of real values hidden
    mean_length: 3.0        # l_m, mean hidden run length (geometric only)
    harden: true            # every harden_every epochs: ratio += ratio_step, mean_length += length_step
    harden_every: 10
    ratio_step: 0.05
    ratio_max: 0.25         # the paper's 37 epochs never hardened past 0.25; reference code: 1.0
    length_step: 1.0
    length_max: 20.0
    harden_validation: false  # true: the validation task hardens too (reference code)

  normalisation:
    method: standard        # standard: per-feature z-score fitted on train; none: raw units (paper)
    position_frame: absolute  # absolute | chunk_start (positions minus the chunk's row 0)

  model:                    # inputs per step and length: the chunks' (x, y, vx, vy, ax, ay; chunking.chunk_length)
    d_model: 128
    n_heads: 8
    n_layers: 3
    d_ff: 512
    dropout: 0.0            # paper: 0.1
    activation: relu        # relu | gelu
    positional_encoding: fixed  # fixed (sinusoids) | learnable (U(-0.02, 0.02), paper)
    scale_input: false      # true: input projection times sqrt(d_model) (paper)
    mask_channel: true      # mask indicator inputs; false = the paper's 602,886 parameters
