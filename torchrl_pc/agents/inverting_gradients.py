"""Inverting gradients, eq (5) of the paper (Hausknecht & Stone, 2016).

The actor outputs an unsquashed action ``p``. In the actor loss the gradient of
the critic with respect to ``p``, ``g = dQ/dp``, is rescaled per action
dimension before it reaches the actor's weights:

.. math::

    g \\leftarrow g \\cdot \\begin{cases}
        (p_{max} - p) / (p_{max} - p_{min}) & \\text{if } g > 0 \\text{ (increase } p) \\\\
        (p - p_{min}) / (p_{max} - p_{min}) & \\text{otherwise}
    \\end{cases}

Inside the bounds the step shrinks as ``p`` nears the bound it moves towards;
outside, the factor turns negative and pushes ``p`` back. The forward pass is
the identity, so the hook composes with any loss: :class:`InvertGradients` is
the last layer of the actor, and TorchRL's ``DDPGLoss`` feeds its output to the
critic unchanged.
"""

from __future__ import annotations

import torch
from torch import nn
from torchrl_pc.validation import ValidationError

__all__ = ["InvertGradients", "invert_gradients"]


class _InvertGradientsFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, p, low, high):
        ctx.save_for_backward(p, low, high)
        return p.view_as(p)

    @staticmethod
    def backward(ctx, grad_out):
        p, low, high = ctx.saved_tensors
        width = high - low
        # grad_out is dLoss/dp = -dQ/dp (the loss is -Q): dQ/dp > 0 <=> grad_out < 0.
        increase = grad_out < 0
        scale = torch.where(increase, (high - p) / width, (p - low) / width)
        return grad_out * scale, None, None


def invert_gradients(p: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Identity on ``p`` whose backward applies eq (5) with bounds ``[low, high]``.

    Parameters
    ----------
    p : tensor ``[..., n_u]``
    low, high : tensor ``[n_u]``

    Examples
    --------
    >>> p = torch.tensor([[25.0]], requires_grad=True)
    >>> q = 2.0 * invert_gradients(p, torch.tensor([0.0]), torch.tensor([100.0]))
    >>> (-q).sum().backward()  # dQ/dp = 2 > 0: scaled by (100 - 25) / 100
    >>> p.grad.item()
    -1.5
    """
    return _InvertGradientsFn.apply(p, low.to(p.dtype), high.to(p.dtype))


class InvertGradients(nn.Module):
    """Module form of :func:`invert_gradients` for the end of an actor network.

    Parameters
    ----------
    low, high : tensor ``[n_u]``
        The hard action bounds.
    margin : float
        Widen the bounds used for the scaling by ``margin * (high - low)`` on
        each side (0 is eq (5) exactly). With the exact bounds the factor is zero
        at a bound, so an action that must sit at the bound (``u = 0`` to hold
        ``y = 0``) is approached ever more slowly; a small margin lets it get
        there while still pulling outliers back. The env clips to the hard bounds.
    """

    def __init__(self, low: torch.Tensor, high: torch.Tensor, *, margin: float = 0.0):
        super().__init__()
        if margin < 0:
            raise ValidationError(f"margin must be >= 0, got {margin}")
        low, high = (
            torch.as_tensor(low, dtype=torch.float32),
            torch.as_tensor(high, dtype=torch.float32),
        )
        if not (low < high).all():
            raise ValidationError(f"need low < high, got low={low.tolist()} high={high.tolist()}")
        pad = margin * (high - low)
        self.register_buffer("low", low - pad)
        self.register_buffer("high", high + pad)
        self.margin = margin

    def forward(self, p: torch.Tensor) -> torch.Tensor:
        return invert_gradients(p, self.low, self.high)

    def extra_repr(self) -> str:
        return f"low={self.low.tolist()}, high={self.high.tolist()}, margin={self.margin}"
