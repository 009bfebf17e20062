"""`python recipes/ddpg_mimo.py [overrides]`: the checkout's way to run the installed
recipe :mod:`torchrl_pc.recipes.ddpg_mimo` (the same as `torchrl-pc train-mimo [overrides]`);
its config is `torchrl_pc/recipes/config/ddpg_mimo.yaml`."""

from torchrl_pc.recipes.ddpg_mimo import main

if __name__ == "__main__":
    main()
