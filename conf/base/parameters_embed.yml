# Embeddings of every chunk with the trained encoder (docs/encoder.md).
embed:
  batch_size: 256
  device: auto        # auto: CUDA when present, else CPU
  num_threads: null   # torch CPU threads; null = torch's default (OMP_NUM_THREADS, else the cores this process may use)
