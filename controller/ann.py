"""The paper's three-layer network, eq. (4): 6 inputs, 7 hidden, 4 outputs.

    F(x) = 1 / (1 + exp(−x / T))

F is evaluated as ½ + ½·tanh(x / 2T), the same function without overflow for large |x|.
`FoldedAnn` rewrites decoded weights once per episode so that the ½·(…) affine parts
and 1/2T are inside the weights, and a forward pass is two (batched) matmuls and two
tanh calls on preallocated buffers. `forward` is the plain, literal version the tests
compare it with.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

N_INPUT, N_HIDDEN, N_OUTPUT = 6, 7, 4


class AnnWeights(NamedTuple):
    """Weights of P networks, each layer's biases appended as its last input row."""

    w1: np.ndarray  # (P, N_INPUT + 1, N_HIDDEN)
    w2: np.ndarray  # (P, N_HIDDEN + 1, N_OUTPUT)


def sigmoid(x: np.ndarray, temperature: float) -> np.ndarray:
    """Eq. (4)."""
    return 1.0 / (1.0 + np.exp(-np.asarray(x) / temperature))


def forward(weights: AnnWeights, inputs: np.ndarray, temperature: float) -> np.ndarray:
    """Eq. (4) output F ∈ (0, 1) of P networks, written out plainly; shape (P, 4)."""
    with np.errstate(over="ignore"):
        x = np.concatenate((inputs, np.ones((inputs.shape[0], 1))), axis=1)
        hidden = sigmoid(np.einsum("pi,pij->pj", x, weights.w1), temperature)
        hidden = np.concatenate((hidden, np.ones((hidden.shape[0], 1))), axis=1)
        return sigmoid(np.einsum("pi,pij->pj", hidden, weights.w2), temperature)


class FoldedAnn:
    """P networks, folded for speed; `forward_tanh` returns 2F − 1 = tanh(z / 2T).

    With `input_scale`, the network takes raw inputs and the normalisation is in W1.
    """

    def __init__(self, weights: AnnWeights, temperature: float,
                 input_scale: np.ndarray | None = None):
        k = 1.0 / (2.0 * temperature)
        self.w1 = weights.w1 * k
        if input_scale is not None:  # normalising the inputs is a row scaling of W1
            self.w1[:, :N_INPUT, :] *= np.asarray(input_scale)[:, None]
        # h = ½ + ½ t  ⇒  h·W + c = t·(½W) + (c + ½ ΣW): fold into the next layer.
        w2 = weights.w2.copy()
        w2[:, N_HIDDEN, :] += 0.5 * weights.w2[:, :N_HIDDEN, :].sum(axis=1)
        w2[:, :N_HIDDEN, :] *= 0.5
        self.w2 = w2 * k
        self.population = self.w1.shape[0]
        # Input and hidden buffers carry a constant 1 in the last column for the biases.
        self.inputs = np.ones((self.population, N_INPUT + 1))
        self._hidden = np.ones((self.population, N_HIDDEN + 1))
        # One network is still run as a stack of one: numpy's stacked matmul computes
        # each network the same way whatever the stack size (a bare 2-D product does not
        # promise that), which keeps single and batched ticks bit-identical.

    def forward_tanh(self, out: np.ndarray | None = None) -> np.ndarray:
        """Forward pass on `self.inputs[:, :6]` (the caller fills it); shape (P, 4)."""
        np.tanh(np.matmul(self.inputs[:, None, :], self.w1)[:, 0, :],
                out=self._hidden[:, :N_HIDDEN])
        return np.tanh(np.matmul(self._hidden[:, None, :], self.w2)[:, 0, :], out=out)
