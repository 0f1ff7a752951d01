"""The learning-curve PNG the zoo launcher leaves next to a trained model."""

from __future__ import annotations

import numpy as np

from sb3_ma3po.common.monitor import read_monitor


def running_mean(values: np.ndarray, window: int = 100) -> np.ndarray:
    """Mean of the latest ``window`` values at every point (fewer at the start), as the thesis plots."""
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    counts = np.minimum(np.arange(1, len(values) + 1), window)
    return (cumulative[1:] - cumulative[np.arange(1, len(values) + 1) - counts]) / counts


def plot_learning_curve(monitor_file: str, png: str, title: str = "") -> str:
    """Team return (running mean of the latest 100 episodes) against joint env steps; returns ``png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = read_monitor(monitor_file)
    if len(episodes["r"]) == 0:
        raise ValueError(f"{monitor_file} holds no finished episode yet")
    steps = np.cumsum(episodes["l"])
    figure, axes = plt.subplots(figsize=(6, 4))
    axes.plot(steps, running_mean(episodes["r"]), color="tab:blue")
    axes.set_xlabel("joint env steps")
    axes.set_ylabel("team return (mean of the latest 100 episodes)")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(png, dpi=100)
    plt.close(figure)
    return png
