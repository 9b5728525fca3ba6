"""Trajectories over the occupancy grid (:mod:`semgraph.viz.trajectory`)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from semgraph.slam.occupancy_grid import OccupancyGrid
from semgraph.viz import Track, plot_trajectories, trajectories_on_axes

from ._scene import png_ok


def _grid() -> OccupancyGrid:
    grid = OccupancyGrid(np.zeros((80, 100)), 0.1, (-2.0, -2.0, 0.0))
    grid.log_odds[:, :3] = 3.0
    grid.log_odds[10:70, 10:90] = -2.0
    return grid


def test_trajectories_on_axes_draws_tracks_grid_and_closures_into_the_callers_axes():
    t = np.linspace(0, 2 * np.pi, 50)
    est = np.stack([3 + 2 * np.cos(t), 3 + 2 * np.sin(t), t], axis=1)  # (T, 3): yaw is ignored
    drift = est[:, :2] * 1.5 + 4.0
    fig = Figure()
    ax, other = fig.subplots(1, 2)
    handles = trajectories_on_axes(ax, [Track("estimate", est), Track("odometry", drift, "tab:red", 2.0, 0.5, False)],
                                   grid=_grid(), loop_closures=[(est[0, :2], est[-2, :2])], margin=1.0)
    assert fig.axes == [ax, other] and ax.get_legend() is None and not other.get_lines()
    assert [h.get_label() for h in handles] == ["estimate", "odometry"]
    assert handles[0].get_xydata() == pytest.approx(est[:, :2])
    assert to_rgb(handles[1].get_color()) == to_rgb("tab:red") and handles[1].get_linewidth() == 2.0
    closures = [line for line in ax.get_lines() if line not in handles]
    assert len(closures) == 1 and closures[0].get_xydata() == pytest.approx(np.array([est[0, :2], est[-2, :2]]))
    # the view: the fit_view track (not the drifting one) plus the margin
    assert ax.get_xlim() == pytest.approx((est[:, 0].min() - 1.0, est[:, 0].max() + 1.0))
    assert ax.get_ylim() == pytest.approx((est[:, 1].min() - 1.0, est[:, 1].max() + 1.0))
    images = [a for a in ax.get_children() if isinstance(a, AxesImage)]
    assert len(images) == 1 and images[0].get_extent() == pytest.approx(list(_grid().extent()))
    # margin=None: the whole grid
    ax2 = Figure().add_subplot()
    trajectories_on_axes(ax2, [Track("estimate", est)], grid=_grid(), margin=None)
    assert (*ax2.get_xlim(), *ax2.get_ylim()) == pytest.approx(_grid().extent())


def test_plot_trajectories_writes_a_png_and_names_bad_input(tmp_path):
    est = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 2.0]])
    fig = plot_trajectories([Track("estimate", est)], grid=_grid(), title="a run", path=tmp_path / "traj.png")
    png_ok(tmp_path / "traj.png")
    assert fig.axes[0].get_title() == "a run"
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["estimate"]
    with pytest.raises(ValueError, match=r"trajectories\[1\] \('bad'\): expected a non-empty \(T, 2\)"):
        plot_trajectories([Track("estimate", est), Track("bad", np.array([[0.0, np.nan]]))])
    with pytest.raises(ValueError, match=r"loop_closures: expected \(K, 2, 2\)"):
        plot_trajectories([Track("estimate", est)], loop_closures=[(0.0, 1.0)])
    with pytest.raises(ValueError, match="no track"):
        plot_trajectories([])
    with pytest.raises(ValueError, match="only PNG"):
        plot_trajectories([Track("estimate", est)], path=tmp_path / "traj.svg")
