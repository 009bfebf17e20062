"""Plants: discretised LTI systems and the paper's catalogue."""

from torchrl_pc.plants.catalogue import (
    DISTILLATION_GAINS,
    PLANTS,
    distillation_column,
    make_plant,
    paper_machine,
)
from torchrl_pc.plants.lti import Box, LTIPlant

__all__ = [
    "Box",
    "LTIPlant",
    "paper_machine",
    "distillation_column",
    "make_plant",
    "PLANTS",
    "DISTILLATION_GAINS",
]
