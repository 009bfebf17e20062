"""What a run is judged by: :class:`Judge` owns the solved criterion (the plant's, or the
family's), its evaluation env and the trim the deployed controller runs inside.
"""

from __future__ import annotations

from torchrl_pc.agents.integral_trim import IntegralTrim, auto_trim, trim_settings
from torchrl_pc.evaluation.criterion import PAPER_PLANTS, criterion_for
from torchrl_pc.evaluation.family_criterion import FamilyCriterion
from torchrl_pc.training.config import TrainConfig
from torchrl_pc.validation import ValidationError

__all__ = ["Judge", "resolve_trim"]


def resolve_trim(cfg, plant, *, band_from: int, family=None) -> dict | None:
    """The run's trim from the ``eval`` section ``cfg``: ``{"gain", "window", "hold"}`` on
    ``plant`` as ``summary.json`` records it, or None without a trim; ``auto`` resolved
    (:func:`~torchrl_pc.agents.auto_trim`, for the ``family`` a run trains on if any; off on
    the paper's two plants, whose figures are the paper's), with ``band_from`` the plant's
    criterion band start."""
    auto = {"gain": None, "hold": None}  # off on the paper's plants ...
    if plant.name not in PAPER_PLANTS or family is not None:  # ... unless off the model
        auto = auto_trim(plant, band_from=band_from, family=family)
    gain = auto["gain"] if cfg.trim_gain == "auto" else cfg.trim_gain
    if gain is None:
        return None
    hold = auto["hold"] if cfg.trim_hold == "auto" else cfg.trim_hold
    return {
        "gain": float(gain),
        "window": float(cfg.trim_window),
        "hold": None if hold is None else int(hold),
    }


class Judge:
    """The criterion, its env and the deployed controller of a run on ``plant``.

    ``trim`` is the run's recorded trim (``{"gain", "window", "hold"}`` or None, from
    ``eval.trim_*``) and ``trim_kwargs`` :class:`~torchrl_pc.agents.IntegralTrim`'s keyword
    arguments for it. Its checkpoint entry is :attr:`STATE_KEYS`: the evaluation env's
    generator.
    """

    STATE_KEYS = ("eval_env_rng",)

    def __init__(self, plant, family, cfg: TrainConfig, *, observation_options: dict):
        self.plant = plant
        self.criterion = criterion_for(plant) if family is None else FamilyCriterion(family)
        self.eval_env = self.criterion.make_env(plant, **observation_options)
        self.trim = resolve_trim(cfg.eval, plant, band_from=self.criterion.band_from, family=family)
        if cfg.collector.trim and self.trim is None:
            raise ValidationError(
                "collector.trim needs eval.trim_gain (the trim to collect with), and "
                f"eval.trim_gain={cfg.eval.trim_gain} gives none on plant {plant.name!r}: "
                "set it to a number"
            )
        # The trim's keyword arguments, once (the eval and the training env share the boxes).
        self.trim_kwargs = (
            None
            if self.trim is None
            else trim_settings(self.trim, self.eval_env.y_box, plant=plant)
        )

    @property
    def name(self) -> str:
        return self.criterion.name

    def deployed(self, action_fn):
        """The controller the criterion judges: ``action_fn``, inside the trim when configured."""
        if self.trim is None:
            return action_fn
        return IntegralTrim(action_fn, self.eval_env.observation_layout, **self.trim_kwargs)

    def evaluate(self, action_fn) -> dict:
        """The criterion's verdict on the deployed ``action_fn``."""
        return self.criterion.evaluate(self.deployed(action_fn), self.plant, env=self.eval_env)

    def controller_spec(self) -> dict:
        """What ``controller.onnx`` holds besides the actor: the observation layout, the
        input bounds and the trim (:func:`~torchrl_pc.training.export.export_controller`)."""
        env = self.eval_env
        return {
            "layout": env.observation_layout,
            "u_low": env.u_box.low,
            "u_high": env.u_box.high,
            "trim_kwargs": self.trim_kwargs,
        }

    def state_dict(self) -> dict:
        return {"eval_env_rng": self.eval_env.get_rng_state()}

    def load_state_dict(self, state: dict) -> None:
        self.eval_env.set_rng_state(state["eval_env_rng"])
