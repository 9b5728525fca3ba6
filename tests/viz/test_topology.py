"""The topological-map figure (:mod:`semgraph.viz.topology`)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from semgraph.viz import plot_topology, room_colours, topology_on_axes

from ._scene import png_ok

PLACES = {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.0), 4: (3.0, 0.5), 5: (4.0, 0.5)}
ROOMS = {1: "a", 2: "a", 3: None, 4: "b", 5: "b"}  # place 3: the doorway between rooms a and b


def test_topology_on_axes_colours_places_by_room_into_the_callers_axes():
    fig = Figure()
    ax, other = fig.subplots(1, 2)
    handles = topology_on_axes(ax, PLACES, edges=[(1, 2), (2, 3), (3, 4), (4, 5)], place_room=ROOMS,
                               placeholders_xy={"ph1": (5.0, 1.0)}, trajectory=np.array([[0, 0], [4, 0.5]]))
    assert fig.axes == [ax, other] and ax.get_legend() is None and not other.collections
    assert [h.get_label() for h in handles] == ["places (colour = room)", "doorway places", "placeholders",
                                                "trajectory"]
    rooms, doorways, placeholders = ax.collections
    assert np.asarray(rooms.get_offsets()).tolist() == [list(PLACES[p]) for p in (1, 2, 4, 5)]
    colours = room_colours(["a", "b"])
    assert rooms.get_facecolors()[:, :3] == pytest.approx(np.array([colours[ROOMS[p]] for p in (1, 2, 4, 5)]))
    assert np.asarray(doorways.get_offsets()).tolist() == [[2.0, 0.0]]
    assert np.asarray(placeholders.get_offsets()).tolist() == [[5.0, 1.0]]
    edges = [line for line in ax.get_lines() if line.get_color() == "0.6"]
    assert len(edges) == 4 and edges[1].get_xydata().tolist() == [[1.0, 0.0], [2.0, 0.0]]


def test_plot_topology_writes_a_png_and_names_bad_input(tmp_path):
    fig = plot_topology(PLACES, place_room=ROOMS, title="five places", path=tmp_path / "topo.png")
    png_ok(tmp_path / "topo.png")
    assert fig.axes[0].get_title() == "five places" and fig.axes[0].get_legend() is not None
    with pytest.raises(ValueError, match=r"edges\[0\]: unknown place 9"):
        plot_topology(PLACES, edges=[(9, 1)])
    with pytest.raises(ValueError, match=r"places_xy\[2\]: expected an \(x, y\)"):
        plot_topology({1: (0, 0), 2: (1, 2, 3)})
    with pytest.raises(ValueError, match="place_room: unknown place 7"):
        plot_topology(PLACES, place_room={7: "a"})
    with pytest.raises(ValueError, match="no places"):
        plot_topology({})
