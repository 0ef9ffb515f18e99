"""The RealNVP normalizing flow of the thesis (Sec. 4.5.1) over per-assembly vectors, built from nflows.

``x`` (standardized) -> affine coupling layers (alternating binary masks, a fixed random permutation
between layers) -> ``z`` under a diagonal Gaussian with learned mean and scale. The log-likelihood is
``log p(x) = log N(z; mu, sigma) + log |det dz/dx|`` (thesis Eq. 3.15); :meth:`DensityFlow.log_prob_parts`
returns both terms (thesis Fig. 5.15).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor, nn

from agents.feasibility.config import FlowConfig
from agents.size_guard import check_model_size, flow_size
from asp_gym.checks import check_int

__all__ = ["DensityFlow", "fit_flow"]


class DensityFlow(nn.Module):
    """A RealNVP flow over ``features``-dimensional vectors, with the standardization of its inputs.

    :param features: input dimension.
    :param config: architecture (:class:`~agents.feasibility.config.FlowConfig`).
    :param seed: seeds the weights and the permutations.
    """

    def __init__(self, features: int, config: FlowConfig | None = None, seed: int = 0) -> None:
        super().__init__()
        check_int("DensityFlow.features", features, lo=1)
        self.config = config or FlowConfig()
        check_model_size(f"DensityFlow(features={features})", flow_size(int(features), self.config),
                         "the flow's num_layers, hidden or blocks, or its input size")  # before building
        self.features = int(features)
        # nflows on use: importing it takes about a second, which scoring with another method never needs
        from nflows.distributions.normal import DiagonalNormal
        from nflows.transforms import CompositeTransform
        from nflows.transforms.coupling import AffineCouplingTransform
        from nflows.transforms.permutations import Permutation

        gen = torch.Generator().manual_seed(int(seed))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(seed))
            layers: list[nn.Module] = []
            for i in range(self.config.num_layers):
                mask = torch.zeros(features)
                mask[i % 2::2] = 1.0
                if features == 1:  # a coupling needs both halves: transform the only feature unconditioned
                    mask = torch.ones(1)
                layers.append(AffineCouplingTransform(mask, self._net_factory()))
                if features > 1:
                    layers.append(Permutation(torch.randperm(features, generator=gen)))
            self.transform = CompositeTransform(layers)
            self.base = DiagonalNormal([features])
        self.register_buffer("mean", torch.zeros(features, dtype=torch.float64))
        self.register_buffer("scale", torch.ones(features, dtype=torch.float64))

    def _net_factory(self) -> Callable[[int, int], nn.Module]:
        cfg = self.config

        from nflows.nn.nets import ResidualNet

        def make(cin: int, cout: int) -> nn.Module:
            return ResidualNet(max(cin, 1), cout, cfg.hidden, num_blocks=cfg.blocks)

        return make

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def set_standardization(self, x: np.ndarray) -> None:
        """Standardize inputs with the mean and standard deviation of ``x`` (N, features)."""
        x = np.asarray(x, dtype=np.float64)
        self.mean.copy_(torch.as_tensor(x.mean(axis=0)))
        self.scale.copy_(torch.as_tensor(np.maximum(x.std(axis=0), 1e-6)))

    def standardize(self, x: np.ndarray | Tensor) -> Tensor:
        x = torch.as_tensor(np.asarray(x, dtype=np.float64))
        return ((x - self.mean) / self.scale).float()

    def log_prob_parts(self, z_in: Tensor) -> tuple[Tensor, Tensor]:
        """``(base log-density, log |det|)`` of standardized inputs (B, features), float32 tensors."""
        z, logdet = self.transform(z_in)
        return self.base.log_prob(z), logdet

    @torch.no_grad()
    def log_likelihood(self, x: np.ndarray, parts: bool = False):
        """Log-likelihood [nats] of raw (unstandardized) vectors ``x`` (N, features), float64 (N,).

        The standardization's constant ``-sum(log scale)`` is included, so values are densities of ``x``.
        With ``parts=True`` returns ``(total, base, logdet)``.
        """
        self.eval()
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.features)
        base, logdet = self.log_prob_parts(self.standardize(x))
        const = -float(torch.log(self.scale).sum())
        base = base.double().numpy()
        logdet = logdet.double().numpy() + const
        total = base + logdet
        return (total, base, logdet) if parts else total

    @torch.no_grad()
    def sample_and_invert(self, num: int, seed: int = 0) -> tuple[Tensor, Tensor]:
        """Draw ``num`` base samples ``z``, map them to inputs ``x = f^-1(z)`` and back: ``(z, f(x))``, equal
        up to float error when the inverse round-trips."""
        gen = torch.Generator().manual_seed(int(seed))
        z = self.base.mean_ + torch.exp(self.base.log_std_) * torch.randn(num, self.features, generator=gen)
        x, _ = self.transform.inverse(z)
        z_back, _ = self.transform(x)
        return z, z_back


def fit_flow(train: np.ndarray, val: np.ndarray, config: FlowConfig | None = None, *, seed: int = 0,
             select: Callable[[DensityFlow], float] | None = None) -> tuple[DensityFlow, dict]:
    """Fit a :class:`DensityFlow` by maximum likelihood on ``train`` (N, F) and keep its best epoch.

    :param train: training vectors (feasible assemblies only).
    :param val: held-out feasible vectors: the default model selection is their mean log-likelihood.
    :param config: :class:`~agents.feasibility.config.FlowConfig`.
    :param seed: seeds weights, permutations, shuffling and the input noise.
    :param select: optional ``select(flow) -> float`` to maximise instead (the thesis: ROC AUC on a mixed
        validation set).
    :return: ``(flow in eval mode, info)``; ``info`` has the history and the best epoch.
    """
    cfg = config or FlowConfig()
    train = np.asarray(train, dtype=np.float64)
    val = np.asarray(val, dtype=np.float64)
    if train.ndim != 2 or len(train) < 2:
        raise ValueError(f"fit_flow: need at least 2 training vectors of shape (N, F), got {train.shape}")
    flow = DensityFlow(train.shape[1], cfg, seed=seed)
    flow.set_standardization(train)
    xt = flow.standardize(train)
    xv = flow.standardize(val) if len(val) else None
    gen = torch.Generator().manual_seed(int(seed) + 1)
    opt = torch.optim.Adam(flow.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    best, best_state, best_epoch, bad = -math.inf, None, 0, 0
    history = []
    for epoch in range(1, cfg.epochs + 1):
        flow.train()
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for i in range(0, len(xt), cfg.batch_size):
            xb = xt[perm[i:i + cfg.batch_size]]
            if cfg.noise_std > 0:
                xb = xb + cfg.noise_std * torch.randn(xb.shape, generator=gen)
            base, logdet = flow.log_prob_parts(xb)
            loss = -(base + logdet).mean()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(flow.parameters(), 10.0)
            opt.step()
            total += float(loss.detach()) * len(xb)
        flow.eval()
        with torch.no_grad():
            if select is not None:
                score = float(select(flow))
            elif xv is not None:
                b, ld = flow.log_prob_parts(xv)
                score = float((b + ld).mean())
            else:
                score = -total / len(xt)
        history.append({"epoch": epoch, "train_nll": total / len(xt), "val_score": score})
        if math.isfinite(score) and score > best:
            best, best_state, best_epoch, bad = score, copy.deepcopy(flow.state_dict()), epoch, 0
        else:
            bad += 1
            if bad >= cfg.patience:
                break
    if best_state is not None:
        flow.load_state_dict(best_state)
    flow.eval()
    info = {"best_epoch": best_epoch, "best_val_score": best, "epochs_run": len(history),
            "parameters": flow.num_parameters(), "history": history,
            "selection": "custom" if select is not None else "val_log_likelihood"}
    return flow, info
