"""Every figure the evaluation report writes reads at a glance: each axis named with a
quantity and a unit, a legend that names every controller and the setpoint and lies off
the data, titles inside the figure, twin axes told apart."""

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from torchrl_pc.baselines import MPCController, PIController
from torchrl_pc.evaluation import criterion_for, run_episodes
from torchrl_pc.evaluation.model_error import model_error_grid, run_model_error
from torchrl_pc.evaluation.plots import plot_responses
from torchrl_pc.evaluation.report import model_error_section
from torchrl_pc.plants import distillation_column, integrating, paper_machine


def _labelled(ax, axis: str) -> bool:
    """The axis is named here or on an axis it shares (a row of panels names it once)."""
    group = ax.get_shared_x_axes() if axis == "x" else ax.get_shared_y_axes()
    get = (lambda a: a.get_xlabel()) if axis == "x" else (lambda a: a.get_ylabel())
    return any(get(a) for a in group.get_siblings(ax))


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def check_figure(fig: Figure, *, entries=()) -> None:
    """The checks of a readable figure; ``entries`` must all be legend labels."""
    FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    frame = fig.bbox
    plots = [ax for ax in fig.axes if ax.get_visible() and ax.has_data()]
    assert plots, "a figure with no data"
    for ax in plots:
        for axis in ("x", "y"):
            assert _labelled(ax, axis), f"an {axis} axis without a label: {ax.get_title()!r}"
        label = ax.get_ylabel() or next(
            a.get_ylabel() for a in ax.get_shared_y_axes().get_siblings(ax) if a.get_ylabel()
        )
        assert "[" in label and label.rstrip().endswith("]"), f"no unit in {label!r}"
    twins = [ax for ax in plots if ax.get_shared_x_axes().get_siblings(ax) != [ax]
             and any(o is not ax and o.bbox.bounds == ax.bbox.bounds for o in plots)]  # fmt: skip
    for ax in twins:  # two y axes over one plot: each line's colour is its axis label's
        line = ax.get_lines()[0]
        assert ax.yaxis.label.get_color() == line.get_color(), ax.get_ylabel()
    for ax in fig.axes:  # tick labels side by side, not run into each other
        ticks = [t.get_window_extent(renderer) for t in ax.get_xticklabels() if t.get_text()]
        for a, b in zip(ticks, ticks[1:], strict=False):
            assert not _overlaps(a, b), f"x tick labels overlap: {ax.get_title()!r}"
    legends = [*fig.legends, *[ax.get_legend() for ax in fig.axes if ax.get_legend()]]
    assert legends, "no legend"
    labels = {t.get_text() for lg in legends for t in lg.get_texts()}
    missing = set(entries) - labels
    assert not missing, f"legend lacks {missing}"
    for lg in legends:
        box = lg.get_window_extent(renderer)
        for ax in plots:
            assert not _overlaps(box, ax.get_window_extent(renderer)), "a legend covers data"
    texts = [fig._suptitle] if fig._suptitle is not None else []
    texts += [ax.title for ax in fig.axes] + [t for lg in legends for t in lg.get_texts()]
    for text in texts:
        if text.get_text():
            e = text.get_window_extent(renderer)
            inside = e.x0 >= frame.x0 - 1 and e.x1 <= frame.x1 + 1 and e.y1 <= frame.y1 + 1
            assert inside and e.y0 >= frame.y0 - 1, f"cut off: {text.get_text()[:60]!r}"


def _trajs(plant, steps=40):
    crit = criterion_for(plant)
    ctrls = {"PI (SIMC)": PIController(plant, tuning="simc"), "MPC (N=10)": MPCController(plant)}
    env = crit.make_env(plant)
    return {n: run_episodes(c, env, y0=crit.y0, y_set=crit.y_set, steps=steps)
            for n, c in ctrls.items()}  # fmt: skip


@pytest.mark.parametrize("make", [paper_machine, distillation_column, integrating])
def test_response_figures_name_every_axis_controller_and_the_setpoint(make):
    plant = make()
    trajs = _trajs(plant)
    fig = plot_responses(trajs, plant=plant, title="nominal: a long description " * 6)
    check_figure(fig, entries=[*trajs, "setpoint", "input bounds"])
    ylabels = [ax.get_ylabel().replace("\n", " ") for ax in fig.axes if ax.get_ylabel()]
    assert ylabels == [*plant.y_labels, *plant.u_labels]  # the catalogue's names and units
    colours = [h.get_color() for h in fig.legends[0].legend_handles[: len(trajs)]]
    assert len(set(colours)) == len(trajs)  # one colour per controller
    for ax in fig.axes:  # ... and each panel's lines in those colours only (episodes: columns)
        drawn = {ln.get_color() for ln in ax.get_lines() if ln.get_linewidth() < 2.0}
        drawn.discard("0.3")  # the input bounds
        assert drawn <= set(colours), drawn


def test_a_plant_without_labels_gets_a_unit_placeholder():
    plant = paper_machine().replace(u_labels=None, y_labels=None)
    assert plant.y_labels == ["y1 [-]"] and plant.u_labels == ["u1 [-]"]
    fig = plot_responses(_trajs(plant, steps=10), plant=plant)
    check_figure(fig, entries=["setpoint"])


def test_the_model_error_figure_is_readable(tmp_path):
    from torchrl_pc.plants import fopdt

    plant = fopdt()
    ctrls = {
        "PI (SIMC)": PIController(plant, tuning="simc"),
        "MPC": MPCController(plant, horizon=30),
    }
    variants = model_error_grid(plant)[:3]
    grid = run_model_error(ctrls, plant, variants=variants)
    written = []
    original = Figure.savefig

    def record(fig, path, *args, **kwargs):
        written.append(fig)
        return original(fig, path, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", record)
        model_error_section(grid, tmp_path, title="fopdt: model error")
    (fig,) = written
    check_figure(fig, entries=[f"{c}: median" for c in ctrls] + [f"{c}: worst" for c in ctrls])


def _report_figures(run_dir):
    """Evaluate ``run_dir`` over every scenario of its plant, keeping each figure the
    report saves (path -> figure) beside the metrics."""
    from torchrl_pc.evaluation.report import evaluate_run

    written = {}
    original = Figure.savefig

    def record(fig, path, *args, **kwargs):
        written[str(path)] = fig
        return original(fig, path, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", record)
        metrics = evaluate_run(run_dir)
    pngs = {str(p) for p in (run_dir / "report").glob("*.png")}
    assert pngs == set(written) and len(pngs) == len(metrics) + 1  # + the learning curve
    for path, fig in written.items():
        name = path.rsplit("/", 1)[1].removesuffix(".png")
        entries = [*metrics[name], "setpoint", "input bounds"] if name in metrics else []
        check_figure(fig, entries=entries)
    return metrics


@pytest.mark.slow
def test_every_figure_the_paper_machine_report_writes_is_readable(tmp_path):
    """A short run on the paper machine, its report over every scenario: every PNG passes
    the checks, the response figures naming every controller of the scenario's table, and
    the report states each scenario's table and every controller's tuning."""
    import json

    from torchrl_pc.evaluation.scenarios import SISO_SCENARIOS
    from torchrl_pc.training import train

    train({"collector": {"total_frames": 1024, "init_random_frames": 256},
           "eval": {"every_frames": 256}, "logger": {"backend": "none"},
           "export": {"onnx": False}},
          tmp_path, progress=False)  # fmt: skip
    metrics = _report_figures(tmp_path)
    assert list(metrics) == list(SISO_SCENARIOS)
    rep = tmp_path / "report"
    assert json.loads((rep / "metrics.json").read_text()).keys() == metrics.keys()
    assert {"ddpg", "deadbeat"} <= set(metrics["nominal"])
    for name in SISO_SCENARIOS:  # the estimator baselines, tuned to each scenario's noise
        assert {"MPC + KF (input d)", "MPC + KF (output d)"} <= set(metrics[name]), name
        assert "PI (SIMC) + filter" in metrics[name], name
    text = (rep / "report.md").read_text()
    assert "| controller |" in text and "![nominal](nominal.png)" in text
    assert text.count("the best baseline on this scenario") == len(SISO_SCENARIOS)
    # the tuning of every controller is stated: SIMC on the paper machine's FOPDT fit
    # (k 0.125, tau 1.89, theta 0.08 s; digital half rule theta + dt/2 = 0.58, tau_c = it:
    # Kc = 1.89 / (0.125 x 1.16) = 13.1, tau_I = min(1.89, 4 x 1.16) = 1.89)
    assert "## Controllers and their tuning" in text
    simc = next(line for line in text.splitlines() if line.startswith("| PI (SIMC) |"))
    assert "SIMC (tau_c = theta)" in simc and "tau_I 1.89" in simc, simc
    kc = float(simc.split("Kc ")[1].split()[0])
    assert kc == pytest.approx(13.1, rel=0.02), simc
    assert "N = 10" in next(line for line in text.splitlines() if line.startswith("| MPC (N=10) |"))


@pytest.mark.slow
def test_every_figure_the_column_report_writes_is_readable(tmp_path):
    """The same over the distillation column's scenarios (two outputs, two inputs)."""
    from torchrl_pc.evaluation.scenarios import MIMO_SCENARIOS
    from torchrl_pc.training import compose_recipe, train

    cfg = compose_recipe("ddpg_mimo", ["logger.backend=none", "collector.total_frames=1024",
                                       "export.onnx=false",
                                       "collector.init_random_frames=256",
                                       "eval.every_frames=512"])  # fmt: skip
    train(cfg, tmp_path, progress=False)
    assert list(_report_figures(tmp_path)) == list(MIMO_SCENARIOS)


def test_bad_labels_are_refused_naming_the_key():
    from torchrl_pc.training.builders import make_plant_from_config
    from torchrl_pc.training.config import make_config
    from torchrl_pc.validation import ValidationError

    with pytest.raises(ValidationError, match=r"plant\.y_labels=\[3\]: must be a list"):
        make_config({"plant": {"y_labels": [3]}})
    with pytest.raises(ValidationError, match=r"plant\.u_labels=\['a', 'b'\]: give 1"):
        make_plant_from_config({"name": "fopdt", "u_labels": ["a", "b"]})
    plant = make_plant_from_config({"name": "fopdt", "y_labels": "temperature [C]"})
    assert plant.y_labels == ["temperature [C]"] and plant.u_labels == ["u1 [-]"]
