"""The genome: the ANN's weights and biases as one flat float vector, and its file.

Layout version 1, 81 genes, in this order (row-major, input index first):

| slice   | what                                  | shape  |
|---------|---------------------------------------|--------|
| 0:42    | input→hidden weights W1[i, j]         | 6 × 7  |
| 42:49   | hidden biases b1[j]                   | 7      |
| 49:77   | hidden→output weights W2[j, k]        | 7 × 4  |
| 77:81   | output biases b2[k]                   | 4      |

Every gene lies in [−GENE_BOUND, +GENE_BOUND]. With the 6 inputs normalised to about
±1 and T = 1 that range can drive every sigmoid from near 0 to near 1 and no further:
larger weights only add flat, saturated regions to the search space.

Files are ``.npz`` written atomically and read with ``allow_pickle=False``: the vector
plus a JSON metadata string (model, joint names, layout version, fitness, seed, …).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import asdict, dataclass, field

import numpy as np

from controller.ann import N_HIDDEN, N_INPUT, N_OUTPUT, AnnWeights
from controller.atomic import atomic_path
from controller.errors import GenomeError

LAYOUT_VERSION = 1
GENE_BOUND = 4.0
_W1 = N_INPUT * N_HIDDEN
_W2 = N_HIDDEN * N_OUTPUT
N_GENES = _W1 + N_HIDDEN + _W2 + N_OUTPUT  # 81


def bounds() -> tuple[np.ndarray, np.ndarray]:
    return np.full(N_GENES, -GENE_BOUND), np.full(N_GENES, GENE_BOUND)


def encode(weights: AnnWeights) -> np.ndarray:
    """AnnWeights of P networks -> (P, N_GENES)."""
    p = weights.w1.shape[0]
    return np.concatenate(
        (
            weights.w1[:, :N_INPUT, :].reshape(p, _W1),
            weights.w1[:, N_INPUT, :],
            weights.w2[:, :N_HIDDEN, :].reshape(p, _W2),
            weights.w2[:, N_HIDDEN, :],
        ),
        axis=1,
    )


def decode(genomes: np.ndarray) -> AnnWeights:
    """(P, N_GENES) or (N_GENES,) -> AnnWeights with a population axis."""
    g = np.atleast_2d(np.asarray(genomes, dtype=float))
    check_vector(g)
    p = g.shape[0]
    o1, o2, o3 = _W1, _W1 + N_HIDDEN, _W1 + N_HIDDEN + _W2
    w1 = np.concatenate((g[:, :o1].reshape(p, N_INPUT, N_HIDDEN), g[:, None, o1:o2]), axis=1)
    w2 = np.concatenate((g[:, o2:o3].reshape(p, N_HIDDEN, N_OUTPUT), g[:, None, o3:]), axis=1)
    return AnnWeights(w1, w2)


def check_vector(g: np.ndarray, where: str = "genome") -> None:
    if g.ndim != 2 or g.shape[1] != N_GENES:
        raise GenomeError(
            f"{where}: expected {N_GENES} genes (layout v{LAYOUT_VERSION}), got shape "
            f"{tuple(g.shape)}; was it written by another version of trex-gait?"
        )
    if not np.all(np.isfinite(g)):
        bad = int(np.argwhere(~np.isfinite(g))[0][-1])
        raise GenomeError(f"{where}: gene {bad} is not finite ({g.reshape(-1, N_GENES)[0, bad]})")


@dataclass
class GenomeMeta:
    """What a genome file records beside the vector."""

    model: str
    joint_names: list[str]
    layout_version: int = LAYOUT_VERSION
    fitness: float | None = None
    seed: int | None = None
    extra: dict = field(default_factory=dict)


def save(path: str | os.PathLike[str], vector: np.ndarray, meta: GenomeMeta) -> None:
    vec = np.asarray(vector, dtype=float).reshape(-1)
    check_vector(vec[None, :])
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as f:
        np.savez(f, genome=vec, meta=np.array(json.dumps(asdict(meta))))


def load(
    path: str | os.PathLike[str],
    model: str | None = None,
    joint_names: tuple[str, ...] | list[str] | None = None,
) -> tuple[np.ndarray, GenomeMeta]:
    """Read and validate a genome file; refuse one meant for another model or joints."""
    where = str(path)
    if not os.path.isfile(path):
        raise GenomeError(f"{where}: no such genome file")
    try:
        with np.load(path, allow_pickle=False) as z:
            vec = np.asarray(z["genome"], dtype=float)
            meta_dict = json.loads(str(z["meta"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as e:
        raise GenomeError(f"{where}: not a trex-gait genome file ({e})") from None
    try:
        meta = GenomeMeta(**meta_dict)
    except TypeError as e:
        raise GenomeError(f"{where}: metadata is malformed ({e})") from None
    if meta.layout_version != LAYOUT_VERSION:
        raise GenomeError(
            f"{where}: layout version {meta.layout_version}, this trex-gait reads "
            f"version {LAYOUT_VERSION}"
        )
    check_vector(vec.reshape(1, -1) if vec.ndim == 1 else vec, where)
    if model is not None and meta.model != model:
        raise GenomeError(f"{where}: genome was evolved for model {meta.model!r}, not {model!r}")
    if joint_names is not None and list(joint_names) != list(meta.joint_names):
        raise GenomeError(
            f"{where}: genome drives joints {meta.joint_names}, the body has {list(joint_names)}"
        )
    if meta.fitness is not None and not math.isfinite(meta.fitness):
        meta.fitness = None
    return vec.reshape(-1), meta
