"""Quiver plots of recorded head poses over the arena (the paper's figures 2 and 3)."""

from __future__ import annotations

import numpy as np

#: the paper's colours for test sets 1..6 (figure 3); training is black
SET_COLOURS = {"train": "black", "test1": "tab:blue", "test2": "red", "test3": "green",
               "test4": "magenta", "test5": "cyan", "test6": "gold"}


def quiver_poses(ax, poses, *, colour="black", label=None, scale=35.0, width=0.0025):
    """Arrows at each head position (x, y) pointing along the head direction theta."""
    poses = np.asarray(poses)
    return ax.quiver(poses[:, 0], poses[:, 1], np.cos(poses[:, 2]), np.sin(poses[:, 2]),
                     color=colour, label=label, scale=scale, width=width, alpha=0.8)


def plot_suite(ax, suite: dict, arena=None, *, sets=None, title=None):
    """Draw ``arena`` from above and a quiver plot of every set of ``suite`` on ``ax``."""
    if arena is not None:
        arena.draw(ax)
    for name in (sets or list(suite)):
        quiver_poses(ax, suite[name].poses, colour=SET_COLOURS.get(name, None), label=name)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    if title:
        ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax
