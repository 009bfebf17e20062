"""`python recipes/sweep.py [overrides]`: the checkout's way to run the installed
recipe :mod:`torchrl_pc.recipes.sweep` (the same as `torchrl-pc sweep [overrides]`);
its config is `torchrl_pc/recipes/config/sweep.yaml`."""

from torchrl_pc.recipes.sweep import main

if __name__ == "__main__":
    main()
