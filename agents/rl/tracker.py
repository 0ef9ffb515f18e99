"""The training callback of :func:`agents.rl.train_rl`: progress bar, held-out learning curve and
throughput."""

from __future__ import annotations

import time
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from agents.evaluation import EpisodeStats
from agents.rl.config import RLConfig
from agents.rl.evaluation import evaluate_rl
from agents.rl.policy import RLPolicy

__all__ = ["Tracker"]


class Tracker(BaseCallback):
    """Progress bar, held-out learning curve (every ``eval_every`` env steps) and throughput."""

    def __init__(self, policy: RLPolicy, eval_items, eval_kwargs: dict[str, Any], cfg: RLConfig) -> None:
        super().__init__()
        self.policy_ = policy
        self.eval_items, self.eval_kwargs, self.cfg = eval_items, eval_kwargs, cfg
        self.curve: list[dict[str, Any]] = []
        self.next_eval = 0
        self.eval_seconds = 0.0
        self.bar = None
        self.t0 = 0.0
        self.final: EpisodeStats | None = None
        self.train_episodes = self.train_successes = 0

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()
        if self.cfg.progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.cfg.total_timesteps, desc=f"train_rl {self.policy_.algo}", unit="step",
                            leave=False, dynamic_ncols=True)
        if self.eval_items:
            self._evaluate()  # the untrained policy: the curve's first point
        self.next_eval = self.cfg.eval_every

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(self.model.n_envs)
        for done, info in zip(self.locals.get("dones", ()), self.locals.get("infos", ()), strict=False):
            if done:  # a training episode ended
                self.train_episodes += 1
                self.train_successes += bool(info.get("is_success"))
        if self.eval_items and self.cfg.eval_every and self.num_timesteps >= self.next_eval:
            self._evaluate()
            while self.next_eval <= self.num_timesteps:
                self.next_eval += self.cfg.eval_every
        return True

    def _evaluate(self) -> EpisodeStats:
        te = time.perf_counter()
        self.model.policy.set_training_mode(False)
        stats = evaluate_rl(self.policy_, self.eval_items, env_kwargs=self.eval_kwargs)
        self.eval_seconds += time.perf_counter() - te
        point = {"timesteps": int(self.num_timesteps), "train_seconds": self.train_seconds,
                 "success_rate": stats.success_rate, "dead_end_rate": stats.dead_end_rate,
                 "invalid_rate": stats.invalid_rate, "by_size": stats.by_size,
                 "train_episodes": self.train_episodes, "train_successes": self.train_successes}
        if self.curve and self.curve[-1]["timesteps"] == point["timesteps"]:
            self.curve[-1] = point
        else:
            self.curve.append(point)
        if self.logger is not None:
            for key in ("success_rate", "dead_end_rate", "invalid_rate"):
                self.logger.record(f"eval/{key}", point[key])
        if self.bar is not None:
            self.bar.set_postfix(eval_success=f"{stats.success_rate:.3f}")
        self.final = stats
        return stats

    @property
    def train_seconds(self) -> float:
        return time.perf_counter() - self.t0 - self.eval_seconds

    def finish(self) -> None:
        self.seconds = self.train_seconds
        if self.eval_items and (not self.curve or self.curve[-1]["timesteps"] != self.num_timesteps):
            self._evaluate()
        if self.bar is not None:
            self.bar.close()

    def summary(self) -> dict[str, Any]:
        steps = int(self.num_timesteps)
        out: dict[str, Any] = {"timesteps": steps, "train_seconds": self.seconds,
                               "steps_per_s": steps / max(self.seconds, 1e-9), "eval_seconds": self.eval_seconds,
                               "train_episodes": self.train_episodes, "train_successes": self.train_successes,
                               "curve": self.curve}
        if self.final is not None:
            f = self.final
            out["final_eval"] = {"episodes": f.episodes, "success_rate": f.success_rate,
                                 "dead_end_rate": f.dead_end_rate, "invalid_rate": f.invalid_rate,
                                 "by_size": f.by_size}
        return out
