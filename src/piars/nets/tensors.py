"""The one conversion of observations, actions and batches into the networks' tensors."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def as_float_tensor(value: Any) -> torch.Tensor:
    """`value` (a tensor, an array, a list, a number) as a float32 tensor; a float32 tensor
    comes back as itself, an array without a copy where its dtype allows."""
    if isinstance(value, torch.Tensor):
        return value if value.dtype == torch.float32 else value.float()
    return torch.as_tensor(np.asarray(value), dtype=torch.float32)
