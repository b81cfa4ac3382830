"""What the Fig. 2 / Fig. 3 figures and the flight's path figure show (issue 21's figure faults, stated as facts).

* Fig. 2's attitude panel plots psi wrapped to [-pi, pi) (unwrapped, a helix's heading grows to 20+ rad and
  flattens phi and theta to a line), with a break where it wraps;
* the reference path is drawn above the flown one (3-D axes drawn in zorder), in Fig. 2 and in ``fbl fly``'s
  path3d, so a flight that follows it closely does not hide it;
* Fig. 3 has one figure legend naming the three error axes (not a legend in one panel only), and the note where a
  run was stopped is in that panel's title, not drawn over its traces.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from fbl.dynamics.presets import preset
from fbl.sim.setup import FlightSetup
from sweeps.fig3 import plot_fig2, plot_fig3, run_fig3
from trajectories.shapes import Helix


@pytest.fixture(scope="module")
def fig3_result():
    # 8 s on the analytic plant: the heading passes 2 pi, and E-L at K_i = 16e3 diverges (stopped) on the way
    setup = FlightSetup(preset("paper-x"), Helix(radius=5.0, rate=1.0, climb=0.5, yaw="tangent"), duration=8.0)
    return run_fig3(setup)


def test_fig2_plots_psi_wrapped_and_the_reference_above_the_flown_path(fig3_result):
    fig = plot_fig2(fig3_result, fig=Figure())
    ax3d, ax = fig.axes
    psi = next(line for line in ax.get_lines() if line.get_label().startswith("ψ")).get_ydata()
    true_psi = fig3_result.flights.q[:, fig3_result.member("cel", 0), 8]
    assert np.nanmax(np.abs(true_psi)) > 2 * np.pi  # the case the fix is for
    assert np.nanmin(psi) >= -np.pi and np.nanmax(psi) < np.pi
    assert np.isnan(psi).sum() >= 1  # broken where it wraps, not joined by a vertical line
    lines = {line.get_label(): line for line in ax3d.get_lines()}
    assert not ax3d.computed_zorder and lines["reference"].get_zorder() > lines["flown"].get_zorder()


def test_fig3_has_a_figure_legend_and_stop_notes_in_titles_not_over_traces(fig3_result):
    fl = fig3_result.flights
    fig = plot_fig3(fig3_result, fig=Figure(figsize=(10, 8)))
    assert len(fig.legends) == 1
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["φ error", "θ error", "ψ error"]
    stopped = [i for i in range(fl.batch_size) if fl.status[i] != "completed"]
    assert stopped, fl.status  # E-L at 16e3 stops within 8 s on this plant
    for ax in fig.axes:
        assert not ax.texts and ax.get_legend() is None  # nothing drawn over the traces
    titles = [ax.get_title() for ax in fig.axes]
    for i in stopped:
        assert sum(f"{fl.status[i]} at t = {fl.t_end[i]:.2f} s" in t for t in titles) >= 1


def test_the_flight_path_figure_draws_the_reference_above_the_flown_path():
    from fbl.sim.recorded import fly_one
    from sweeps.flight_plots import plot_path

    f = fly_one(FlightSetup(preset("paper-x"), Helix(), duration=0.5), "cel")
    ax = plot_path(f, ax=Figure().add_subplot(1, 1, 1, projection="3d")).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert not ax.computed_zorder and lines["reference"].get_zorder() > lines["flown"].get_zorder()


def test_fig3_files_are_png_by_default_pdf_on_request_and_the_same_from_the_figure_worker(fig3_result, tmp_path):
    """``write_fig3`` writes fig3/fig2 as PNG only unless PDFs are asked for, and the files drawn by a
    :class:`~sweeps.flight_plots.FigureWorker` (forked before the work) are byte for byte the ones drawn here."""
    from sweeps.fig3 import write_fig3
    from sweeps.flight_plots import FigureWorker

    here, there = tmp_path / "here", tmp_path / "worker"
    here.mkdir()
    there.mkdir()
    names = {p.name for p in write_fig3(fig3_result, here, {})}
    assert names == {"fig3.png", "fig2.png", "runs.csv", "summary.json"}
    with FigureWorker() as worker:
        assert worker.started
        names = {p.name for p in write_fig3(fig3_result, there, {}, ("png", "pdf"), worker)}
    assert names == {"fig3.png", "fig2.png", "fig3.pdf", "fig2.pdf", "runs.csv", "summary.json"}
    for name in ("fig3.png", "fig2.png", "runs.csv"):
        assert (here / name).read_bytes() == (there / name).read_bytes(), name
    assert (there / "fig3.pdf").read_bytes().startswith(b"%PDF")


def test_write_fig3_refuses_an_unknown_format(fig3_result, tmp_path):
    from fbl.errors import ParameterError
    from sweeps.fig3 import write_fig3

    with pytest.raises(ParameterError, match="formats"):
        write_fig3(fig3_result, tmp_path, {}, ("svg",))


def test_a_figure_worker_whose_job_fails_raises_fbl_error(fig3_result, tmp_path):
    from fbl.errors import FblError
    from sweeps.fig3 import write_figures
    from sweeps.flight_plots import FigureWorker

    blocked = tmp_path / "a-file"
    blocked.write_text("")  # a regular file where the directory should be: no figure can be written under it
    with FigureWorker() as worker:
        worker.submit(write_figures, fig3_result, blocked / "fig3", ("png",))
        with pytest.raises(FblError, match="writing the figures failed"):
            worker.wait()
    assert not worker.started
    with pytest.raises(FblError, match="not running"):
        worker.submit(write_figures, fig3_result, tmp_path, ("png",))


def _crowded_tick_labels(ax, renderer) -> dict[str, list[str]]:
    """The x and y tick labels of a 3-D axes that a reader cannot tell apart: neighbours (inside the axis limits)
    whose boxes, centred on the projected ticks, are less than a space apart horizontally and less than a line
    apart vertically."""
    from mpl_toolkits.mplot3d import proj3d

    lims = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
    crowded = {}
    for i, axis in enumerate((ax.xaxis, ax.yaxis)):
        ticks = [(loc, t) for loc, t in zip(axis.get_ticklocs(), axis.get_ticklabels(), strict=False)
                 if lims[i, 0] <= loc <= lims[i, 1] and t.get_text()]
        pts = np.tile(lims[:, 0], (len(ticks), 1))
        pts[:, i] = [loc for loc, _ in ticks]
        xs, ys, _ = proj3d.proj_transform(pts[:, 0], pts[:, 1], pts[:, 2], ax.get_proj())
        centre = ax.transData.transform(np.c_[xs, ys])
        prop = ticks[0][1].get_fontproperties()
        size = [renderer.get_text_width_height_descent(t.get_text(), prop, ismath=False)[:2] for _, t in ticks]
        space = renderer.get_text_width_height_descent("a a", prop, ismath=False)[0] - \
            renderer.get_text_width_height_descent("aa", prop, ismath=False)[0]
        w, h = max(s[0] for s in size), max(s[1] for s in size)
        d = np.abs(np.diff(centre, axis=0))
        bad = np.flatnonzero((d[:, 0] < w + space) & (d[:, 1] < h + space))
        if bad.size:
            crowded[axis.axis_name] = [ticks[j][1].get_text() for j in bad]
    return crowded


@pytest.mark.parametrize("name", ["helix", "lissajous", "circle", "circle-fixed-heading", "lemniscate"])
def test_the_flight_path_figure_keeps_its_tick_labels_apart(name):
    """Issue 30: the lissajous path3d's x labels ran together ("−2.0−1.5−1.0…", eight labels of 31 px 31 px apart);
    on every named path the labels of x and y are at least a space apart where they are side by side."""
    from fbl.sim.recorded import fly_one
    from sweeps.flight_plots import plot_path
    from trajectories.registry import make_trajectory

    f = fly_one(FlightSetup(preset("paper-x"), make_trajectory(name), duration=2.0), "cel")
    fig = plot_path(f)
    fig.canvas.draw()
    assert _crowded_tick_labels(fig.axes[0], fig.canvas.get_renderer()) == {}
