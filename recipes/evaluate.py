"""`python recipes/evaluate.py [overrides]`: the checkout's way to run the installed
recipe :mod:`torchrl_pc.recipes.evaluate` (the same as `torchrl-pc evaluate [overrides]`);
its config is `torchrl_pc/recipes/config/evaluate.yaml`."""

from torchrl_pc.recipes.evaluate import main

if __name__ == "__main__":
    main()
