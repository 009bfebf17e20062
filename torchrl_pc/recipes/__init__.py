"""The recipes: hydra apps that train, evaluate and sweep, with their configs.

Each module is one command of ``torchrl-pc`` (:mod:`torchrl_pc.cli`) and of the
checkout's ``python recipes/<name>.py`` shims:

==================  ==========================  ================================
command             module                      config (under :data:`CONFIG_DIR`)
==================  ==========================  ================================
``train``           :mod:`.ddpg_siso`           ``ddpg_siso.yaml``
``train-mimo``      :mod:`.ddpg_mimo`           ``ddpg_mimo.yaml``
``evaluate``        :mod:`.evaluate`            ``evaluate.yaml``
``sweep``           :mod:`.sweep`               ``sweep.yaml``
==================  ==========================  ================================

``config/plant/*.yaml`` is the catalogue as config groups (``plant=fopdt``) and
``config/preset/*.yaml`` the hyperparameter sets (``preset=paper``). The configs ship
inside the package, so an installed wheel trains without a checkout.
"""

from pathlib import Path

__all__ = ["CONFIG_DIR"]

#: The recipes' hydra config folder, inside the installed package.
CONFIG_DIR = Path(__file__).resolve().parent / "config"
