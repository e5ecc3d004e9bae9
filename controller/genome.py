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
from typing import BinaryIO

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
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as f:
        write(f, vector, meta)


def write(f: BinaryIO, vector: np.ndarray, meta: GenomeMeta) -> None:
    """The genome file's bytes into an open file (`save` makes it atomic)."""
    vec = np.asarray(vector, dtype=float).reshape(-1)
    check_vector(vec[None, :])
    np.savez(f, genome=vec, meta=np.array(json.dumps(asdict(meta))))


def _meta(d: object, where: str) -> GenomeMeta:
    """Genome metadata, every field's type checked (a file is data, not trusted code)."""
    if not isinstance(d, dict):
        raise GenomeError(f"{where}: metadata must be a JSON object, got {type(d).__name__}")
    known = {f for f in GenomeMeta.__dataclass_fields__}
    unknown = sorted(set(d) - known)
    if unknown:
        raise GenomeError(f"{where}: metadata field {unknown[0]!r} is unknown")
    for key in ("model", "joint_names"):
        if key not in d:
            raise GenomeError(f"{where}: metadata lacks {key!r}")
    if not isinstance(d["model"], str) or not d["model"]:
        raise GenomeError(f"{where}: metadata model must be a model name, got {d['model']!r}")
    names = d["joint_names"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise GenomeError(f"{where}: metadata joint_names must be a list of names")
    if not isinstance(d.get("extra", {}), dict):
        raise GenomeError(f"{where}: metadata extra must be a JSON object")
    v = d.get("layout_version", LAYOUT_VERSION)
    if isinstance(v, bool) or not isinstance(v, int):
        raise GenomeError(f"{where}: metadata layout_version must be a whole number, got {v!r}")
    for key in ("fitness", "seed"):
        x = d.get(key)
        if x is not None and (isinstance(x, bool) or not isinstance(x, int | float)):
            raise GenomeError(f"{where}: metadata {key} must be a number or null, got {x!r}")
    return GenomeMeta(**d)


def load(
    path: str | os.PathLike[str],
    model: str | None = None,
    joint_names: tuple[str, ...] | list[str] | None = None,
) -> tuple[np.ndarray, GenomeMeta]:
    """Read and validate a genome file; refuse one meant for another model or joints."""
    where = str(path)
    if os.path.isdir(path):
        raise GenomeError(f"{where}: is a folder, not a genome file (a run folder holds "
                          f"best.npz)")
    if not os.path.exists(path):
        raise GenomeError(f"{where}: no such genome file")
    if not os.path.isfile(path):
        raise GenomeError(f"{where}: not a regular file (a genome is an .npz file)")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        why = ("an empty file" if os.path.getsize(path) == 0 else
               "not an .npz archive" if isinstance(e, ValueError | zipfile.BadZipFile)
               else type(e).__name__)
        raise GenomeError(f"{where}: not a trex-gait genome file ({why})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise GenomeError(f"{where}: a single .npy array, not a trex-gait genome file (an "
                          f".npz with 'genome' and 'meta')")
    try:
        with z:
            if not {"genome", "meta"} <= set(z.files):
                raise GenomeError(f"{where}: not a trex-gait genome file (an .npz with "
                                  f"'genome' and 'meta' arrays)")
            raw = z["genome"]
            meta_dict = json.loads(str(z["meta"]))
    except GenomeError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, UnicodeDecodeError,
            RecursionError) as e:
        raise GenomeError(f"{where}: not a trex-gait genome file ({type(e).__name__})"
                          ) from None
    if not np.issubdtype(raw.dtype, np.integer) and not np.issubdtype(raw.dtype, np.floating):
        raise GenomeError(f"{where}: genes must be real numbers, got dtype {raw.dtype}")
    vec = np.asarray(raw, dtype=float)
    meta = _meta(meta_dict, where)
    if meta.layout_version != LAYOUT_VERSION:
        raise GenomeError(
            f"{where}: layout version {meta.layout_version}, this trex-gait reads "
            f"version {LAYOUT_VERSION}"
        )
    check_vector(vec.reshape(1, -1) if vec.ndim == 1 else vec, where)
    if np.any(np.abs(vec) > GENE_BOUND):
        bad = int(np.argmax(np.abs(vec.reshape(-1)) > GENE_BOUND))
        raise GenomeError(f"{where}: gene {bad} = {vec.reshape(-1)[bad]:g} lies outside "
                          f"±{GENE_BOUND:g}, the genome's range")
    if model is not None and meta.model != model:
        raise GenomeError(f"{where}: genome was evolved for model {meta.model!r}, not {model!r}")
    if joint_names is not None and list(joint_names) != list(meta.joint_names):
        raise GenomeError(
            f"{where}: genome drives joints {meta.joint_names}, the body has {list(joint_names)}"
        )
    if meta.fitness is not None and not math.isfinite(meta.fitness):
        meta.fitness = None
    return vec.reshape(-1), meta
