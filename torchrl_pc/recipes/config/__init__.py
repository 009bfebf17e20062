"""The recipes' hydra configs: a package, so that hydra finds them in an installed wheel
as ``pkg://torchrl_pc.recipes.config``."""
