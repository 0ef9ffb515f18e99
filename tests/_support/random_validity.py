"""A real learned-validity network with seeded random weights, and generated assemblies of a given size: known
inputs for the best sequence score's tests (no fitting)."""

from __future__ import annotations

import numpy as np


def random_validity(seed: int, scale: float = 2.0):
    """A :class:`agents.validity_model.ValidityModel` whose weights are drawn from a seeded numpy Generator (probabilities
    spread over (0, 1), unlike a trained model's near-0/1 ones, so ties are rare and the orders differ)."""
    import torch

    from agents.validity_model import ValidityModel, ValidityModelConfig

    rng = np.random.default_rng(seed)
    model = ValidityModel(ValidityModelConfig(hidden=8, layers=1))
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.from_numpy(rng.normal(0.0, scale / max(1, p.shape[-1]) ** 0.5, p.shape)))
    return model.eval()


def generated_assembly(num_parts: int, seed: int):
    """A natural random assembly of exactly ``num_parts`` parts (asp_gym.generator; no MuJoCo)."""
    from asp_gym.generator import AssemblyGenerator

    gen = AssemblyGenerator(min_parts=num_parts, max_parts=num_parts)
    return gen.generate(num_parts, np.random.default_rng(seed))
