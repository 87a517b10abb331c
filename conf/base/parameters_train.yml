# Trajectory encoder training (docs/encoder.md). Paper values (METHOD.md §3) as defaults, except
# where docs/encoder.md names a deviation (normalisation, mask channel). Override any of them with
# kedro run --params=train.max_epochs=2,train.model.d_model=32
train:
  seed: 42
  max_epochs: 37            # the paper's chosen model trained 37 epochs
  batch_size: 256
  learning_rate: 5.011e-4   # Adam
  l2_output: 0.05           # L2 on the output layer's weight
  grad_clip: 4.0            # max gradient norm; 0 = no clipping
  patience: 10              # early stopping on the validation loss; 0 = off
  min_delta: 0.0
  loss: all                 # all: MSE over every non-padded value (paper); masked: hidden values only (Zerveas)
  device: auto              # auto: CUDA when present, else CPU
  num_threads: null         # torch CPU threads; null = all cores
  deterministic: true       # torch.use_deterministic_algorithms during training
  precision: float32        # float32 | bfloat16 (autocast; faster on CPUs with AMX and on GPUs)
  progress: true            # tqdm bar per epoch with train and validation loss

  masking:
    distribution: bernoulli # bernoulli (paper) | geometric (Zerveas)
    mode: concurrent        # concurrent: all features of a step (paper) | separate: per feature
    ratio: 0.1              # r, share of real values hidden
    mean_length: 3.0        # l_m, mean hidden run length (geometric only)
    harden: true            # every harden_every epochs: ratio += ratio_step, mean_length += length_step
    harden_every: 10
    ratio_step: 0.05
    ratio_max: 1.0
    length_step: 1.0
    length_max: 20.0
    harden_validation: false  # true: the validation task hardens too (reference code)

  normalisation:
    method: standard        # standard: per-feature z-score fitted on train; none: raw units (paper)
    position_frame: absolute  # absolute | chunk_start (positions minus the chunk's row 0)

  model:
    n_features: 6           # x, y, vx, vy, ax, ay
    max_len: 50             # chunk length
    d_model: 128
    n_heads: 8
    n_layers: 3
    d_ff: 512
    dropout: 0.1
    activation: relu        # relu | gelu
    positional_encoding: learnable  # learnable (U(-0.02, 0.02)) | fixed (sinusoids)
    mask_channel: true      # mask indicator inputs; false = the paper's 602,886 parameters
