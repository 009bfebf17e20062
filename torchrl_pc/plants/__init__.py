"""Plants: discretised LTI systems, the paper's two, a catalogue of textbook loops, and
nonlinear processes (batched ODEs) with their linearisations."""

from torchrl_pc.plants.catalogue import (
    DISTILLATION_GAINS,
    EXOTHERMIC_CSTR,
    LTI_PLANTS,
    WOOD_BERRY,
    delay_dominant,
    distillation_column,
    fopdt,
    integrating,
    inverse_response,
    lag_dominant,
    paper_machine,
    sopdt,
    unstable,
    wood_berry,
    quadruple_tank,
    quadruple_tank_nmp,
)
from torchrl_pc.plants.lti import Box, LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant, OperatingPoint
from torchrl_pc.plants.nonlinear_catalogue import (
    NONLINEAR_PLANTS,
    PCGYM_CSTR_TASK,
    VAN_DE_VUSSE,
    cstr,
    four_tank,
    four_tank_nmp,
    van_de_vusse,
)
from torchrl_pc.plants.registry import PLANTS, build_plant, make_plant

__all__ = [
    "Box",
    "LTIPlant",
    "NonlinearPlant",
    "OperatingPoint",
    "cstr",
    "four_tank",
    "four_tank_nmp",
    "van_de_vusse",
    "NONLINEAR_PLANTS",
    "PCGYM_CSTR_TASK",
    "paper_machine",
    "distillation_column",
    "fopdt",
    "sopdt",
    "lag_dominant",
    "delay_dominant",
    "inverse_response",
    "integrating",
    "unstable",
    "wood_berry",
    "quadruple_tank",
    "quadruple_tank_nmp",
    "make_plant",
    "build_plant",
    "PLANTS",
    "LTI_PLANTS",
    "DISTILLATION_GAINS",
    "WOOD_BERRY",
    "EXOTHERMIC_CSTR",
    "VAN_DE_VUSSE",
]
