"""The ``torchrl-pc`` command: the recipes, the catalogue and the config reference.

::

    torchrl-pc train [overrides]        train a controller (config/ddpg_siso.yaml)
    torchrl-pc train-mimo [overrides]   the distillation column (ddpg_mimo.yaml)
    torchrl-pc evaluate run=<run_dir>   the run against SIMC PI and MPC, into <run>/report/
    torchrl-pc sweep [overrides]        a Ray Tune sweep (the ``ray`` extra)
    torchrl-pc catalogue                the plants ``plant=<name>`` can name
    torchrl-pc keys [section]           every config key: default, allowed, meaning

The first four are the hydra apps of :mod:`torchrl_pc.recipes`: everything after the
command is theirs (``key=value`` overrides, ``--help``, ``--cfg job``), exactly as
``python recipes/<name>.py`` in a checkout takes it.

Examples
--------
>>> main(["keys", "loss.nope"])
Traceback (most recent call last):
...
torchrl_pc.validation.ValidationError: unknown section 'loss.nope'; the schema has [...]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import import_module

__all__ = ["main", "RECIPE_COMMANDS"]

#: Command -> (the recipe module it runs, what it does).
RECIPE_COMMANDS = {
    "train": ("torchrl_pc.recipes.ddpg_siso", "train a controller on a SISO plant (any plant=)"),
    "train-mimo": ("torchrl_pc.recipes.ddpg_mimo", "train on the distillation column (MIMO)"),
    "evaluate": ("torchrl_pc.recipes.evaluate", "a run against SIMC PI and MPC: run=<run_dir>"),
    "sweep": ("torchrl_pc.recipes.sweep", "a sweep on Ray Tune (pip install 'torchrl-pc[ray]')"),
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``torchrl-pc <command> ...`` (``argv`` without the program name).

    A recipe command hands the rest of the line to its hydra app; ``catalogue`` and
    ``keys`` print and return 0. Bad input exits with status 2 and one line.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in RECIPE_COMMANDS:
        module, _ = RECIPE_COMMANDS[argv[0]]
        sys.argv = [f"torchrl-pc {argv[0]}", *argv[1:]]  # hydra reads sys.argv
        import_module(module).main()
        return 0
    args = _parser().parse_args(argv)
    if args.command == "catalogue":
        print(_catalogue())
    elif args.command == "keys":
        from torchrl_pc.training.config_keys import config_keys, format_keys, markdown_keys

        rows = config_keys(args.section)
        print(markdown_keys(rows) if args.markdown else format_keys(rows), end="\n")
    else:
        _parser().print_help()
    return 0


def _parser() -> argparse.ArgumentParser:
    from torchrl_pc import __version__

    parser = argparse.ArgumentParser(
        prog="torchrl-pc",
        description="Deep RL process control on TorchRL: train, evaluate and sweep "
        "controllers. The recipe commands take hydra overrides (key=value); "
        "`torchrl-pc keys` lists every key.",
    )
    parser.add_argument("--version", action="version", version=f"torchrl-pc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="command")
    for name, (_, what) in RECIPE_COMMANDS.items():
        sub.add_parser(name, help=what, add_help=False)
    sub.add_parser("catalogue", help="the catalogue plants (plant=<name>)")
    keys = sub.add_parser("keys", help="every config key: default, allowed values, meaning")
    keys.add_argument("section", nargs="?", help="one section: env, agent, plant.family, ...")
    keys.add_argument("--markdown", action="store_true", help="as Markdown tables")
    return parser


def _catalogue() -> str:
    """The catalogue as a table: name, channels, sample time, dead time, what it is."""
    from torchrl_pc.plants.registry import PLANTS

    rows = [("plant=", "u x y", "dt", "dead time", "what it is")]
    for name, factory in PLANTS.items():
        p = factory()
        delay = max(p.input_delay)
        doc = (factory.__doc__ or "").strip().splitlines()[0].rstrip(".")
        rows.append(
            (
                name,
                f"{p.n_u} x {p.n_y}",
                f"{p.dt:g} {p.time_unit}",
                f"{delay} samples" if delay else "-",
                doc,
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [
        "  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4]
        for r in rows
    ]
    return "\n".join(lines)


def entry_point() -> None:
    """The console script: :func:`main`, bad input as one line and exit status 2
    (:func:`~torchrl_pc.validation.bad_input_exits`)."""
    from torchrl_pc.validation import bad_input_exits

    with bad_input_exits():
        raise SystemExit(main())


if __name__ == "__main__":
    entry_point()
