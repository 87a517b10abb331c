"""embed pipeline: one deterministic embedding per chunk, in chunk order, e0..e{d-1} columns."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from kedro.io import DataCatalog, MemoryDataset
from kedro.runner import SequentialRunner

from ped_pipeline.encoder import EncoderConfig, TrajectoryEncoder, fit_normaliser
from ped_pipeline.pipelines.embed import create_pipeline
from ped_pipeline.pipelines.embed.nodes import embed_all_chunks
from ped_pipeline.trajectories import DT, chunk_tensor, chunk_tracks

PARAMS = {"batch_size": 7, "device": "cpu", "num_threads": 1}


def hand_made_chunks(n_tracks: int = 6, rows: int = 80) -> pd.DataFrame:
    rng = np.random.default_rng(1)
    parts = []
    for i in range(n_tracks):
        t = np.arange(rows) * DT
        v = rng.normal(size=2)
        parts.append(
            pd.DataFrame(
                {
                    "intersection": "A",
                    "recording": "A/r",
                    "track_id": f"A/r/P{i}",
                    "frame": np.arange(rows),
                    "t": t,
                    "x": v[0] * t,
                    "y": v[1] * t,
                    "vx": v[0],
                    "vy": v[1],
                    "ax": 0.0,
                    "ay": rng.normal(size=rows) * 0.1,
                }
            )
        )
    chunks, _ = chunk_tracks(pd.concat(parts, ignore_index=True))
    return chunks


@pytest.fixture(scope="module")
def trained():
    torch.manual_seed(0)
    model = TrajectoryEncoder(EncoderConfig(d_model=16, n_heads=2, n_layers=1, d_ff=32))
    model.train()
    chunks = hand_made_chunks()
    _, values, padding = chunk_tensor(chunks)
    with torch.no_grad():  # move the BatchNorm running statistics away from their initial values
        model(torch.tensor(values, dtype=torch.float32), torch.tensor(padding))
    return model.eval(), fit_normaliser(values, padding).to_dict(), chunks


def test_one_row_per_chunk_in_chunk_order_and_deterministic(trained):
    model, normalisation, chunks = trained
    table = embed_all_chunks(model, normalisation, chunks, PARAMS)
    assert list(table.columns) == ["chunk_id", *[f"e{i}" for i in range(16)]]
    assert table["chunk_id"].tolist() == chunks["chunk_id"].unique().tolist()
    assert (table.dtypes.iloc[1:] == np.float32).all()
    again = embed_all_chunks(model, normalisation, chunks, {**PARAMS, "batch_size": 1024})
    pd.testing.assert_frame_equal(table, again)  # batch size does not matter, no randomness


def test_padded_steps_do_not_change_embeddings(trained):
    model, normalisation, chunks = trained
    changed = chunks.copy()
    changed.loc[changed["is_padding"], ["x", "ax"]] = 99.0
    pd.testing.assert_frame_equal(
        embed_all_chunks(model, normalisation, chunks, PARAMS),
        embed_all_chunks(model, normalisation, changed, PARAMS),
    )


def test_pipeline_on_an_in_memory_catalog(trained):
    model, normalisation, chunks = trained
    catalog = DataCatalog(
        {
            "encoder_model": MemoryDataset(model, copy_mode="assign"),
            "encoder_normalisation": MemoryDataset(normalisation),
            "chunks": MemoryDataset(chunks),
            "params:embed": MemoryDataset(PARAMS),
            "embeddings": MemoryDataset(),
        }
    )
    SequentialRunner().run(create_pipeline(), catalog)
    assert len(catalog.load("embeddings")) == chunks["chunk_id"].nunique()


def test_chunks_of_another_length_are_a_clear_error(trained):
    model, normalisation, _ = trained
    short = hand_made_chunks()
    short = short[short["step"] < 40]
    with pytest.raises(ValueError, match="chunks have 40 steps, the encoder was trained on 50"):
        embed_all_chunks(model, normalisation, short, PARAMS)
