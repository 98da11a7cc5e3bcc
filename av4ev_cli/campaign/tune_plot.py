"""``av4ev tune --plot``: one page of Optuna's matplotlib plots of the study: the optimisation history, the
Pareto front (``--multi``) and the parameters' importance; a plot that cannot be drawn yet is a note on the page."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

LAP = "mean lap time (s)"
MARGIN = "least margin (m)"
MIN_FOR_IMPORTANCE = 2  # complete trials Optuna's importance needs


def _panels(study: Any, multi: bool) -> tuple[list[tuple[str, Callable[[], Any]]], list[str]]:
    """The plots to draw (title, a call returning its Axes) and the notes for those that cannot be drawn."""
    import optuna.visualization.matplotlib as ovm
    from optuna.trial import TrialState

    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    target = (lambda t: t.values[0]) if multi else None
    panels: list[tuple[str, Callable[[], Any]]] = []
    if not complete:
        return [], ["no complete trial yet: no optimisation history, Pareto front or importance"]
    panels.append(("optimisation history", lambda: ovm.plot_optimization_history(study, target=target,
                                                                                 target_name=LAP)))
    if multi:
        panels.append(("Pareto front", lambda: ovm.plot_pareto_front(study, target_names=[LAP, MARGIN])))
    notes = []
    if len(complete) < MIN_FOR_IMPORTANCE:
        notes.append(f"the parameters' importance needs {MIN_FOR_IMPORTANCE} complete trials, the study has "
                     f"{len(complete)}")
    else:
        panels.append(("parameter importance", lambda: ovm.plot_param_importances(study, target=target,
                                                                                  target_name=LAP)))
    return panels, notes


def _pixels(draw: Callable[[], Any]) -> Any:
    """The panel's figure as an RGBA array; the figure closed."""
    import numpy as np

    from av4ev_cli.plotting import _pyplot

    plt = _pyplot()

    ax = draw()
    fig = ax.figure if hasattr(ax, "figure") else ax.flat[0].figure
    try:
        fig.set_size_inches(8, 4.5)
        fig.tight_layout()
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba()).copy()
    finally:
        plt.close(fig)


def write_plot(study: Any, multi: bool, path: Path) -> list[str]:
    """Draw the page to ``path`` (format by suffix, through plotting.save_figure); the notes (also on the page)."""
    import warnings

    from av4ev_cli.plotting import _pyplot, save_figure

    plt = _pyplot()

    panels, notes = _panels(study, multi)
    images = []
    for title, draw in panels:
        try:
            with warnings.catch_warnings():  # Optuna's advice on its own plots is not the user's to read
                warnings.simplefilter("ignore")
                images.append((title, _pixels(draw)))
        except (ValueError, RuntimeError, ZeroDivisionError) as exc:  # Optuna cannot draw it from these trials
            notes.append(f"no {title}: {' '.join(str(exc).split())}")
    rows = max(1, len(images))
    fig, axes = plt.subplots(rows, 1, figsize=(8, 4.5 * rows + (0.4 if notes else 0)), squeeze=False)
    for ax, (_title, image) in zip(axes.flat, images, strict=False):
        ax.imshow(image)
        ax.set_axis_off()
    if not images:
        axes.flat[0].set_axis_off()
    fig.suptitle(f"av4ev tune: study {study.study_name!r}, {len(study.trials)} trials")
    if notes:
        fig.text(0.02, 0.005, "\n".join(notes), fontsize=9, va="bottom")
    fig.tight_layout(rect=(0, 0.03 * len(notes), 1, 0.97))
    save_figure(fig, path)
    return notes
