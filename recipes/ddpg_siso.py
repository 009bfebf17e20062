"""`python recipes/ddpg_siso.py [overrides]`: the checkout's way to run the installed
recipe :mod:`torchrl_pc.recipes.ddpg_siso` (the same as `torchrl-pc train [overrides]`);
its config is `torchrl_pc/recipes/config/ddpg_siso.yaml`."""

from torchrl_pc.recipes.ddpg_siso import main

if __name__ == "__main__":
    main()
