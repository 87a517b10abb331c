# ETH/UCY: an observed window of 8 rows (3.2 s at 2.5 Hz), so the adaptive difficulty's causal
# velocity is over 3 rows (it needs 2 * v0_rows + 1 rows), as ingest.causal_window is here.
calibration:
  adaptive:
    v0_rows: 3
