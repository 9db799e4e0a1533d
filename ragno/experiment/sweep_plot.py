"""The sweep's plots: each metric against each swept parameter, one colour per gait (PNG).

The colours are the gait when it is swept, else the first other swept parameter that is
not a number (`gait.leveling`, ...), else the gait each case ended with.

matplotlib is the optional extra `sweep` (`pip install 'ragno[sweep]'`); without it the
sweep writes its table and says that it drew no plot.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

_COLOURS = {"tripod": "tab:blue", "ripple": "tab:orange", "wave": "tab:green"}
_DPI = 80


def available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def numeric_params(rows: list[dict], params: list[str]) -> list[str]:
    """The swept parameters with numbers and more than one value (the x axes)."""
    out = []
    for p in params:
        vals = {r.get(p) for r in rows if r.get(p) is not None}
        if len(vals) > 1 and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in vals
        ):
            out.append(p)
    return out


def series_key(rows: list[dict], params: list[str]) -> str | None:
    """The parameter the colours stand for (None: the gait each case ended with)."""
    numeric = numeric_params(rows, params)
    cats = [p for p in params if p not in numeric and len({str(r.get(p)) for r in rows}) > 1]
    return "gait" if "gait" in cats else (cats[0] if cats else None)


def _series(rows: list[dict], param: str, metric: str, gait_key: str | None):
    """{colour label: [(x, y), ...]} over the cases that finished with this metric."""
    out = defaultdict(list)
    for r in rows:
        x, y = r.get(param), r.get(metric)
        if r.get("status") != "ok" or not isinstance(y, int | float) or isinstance(y, bool):
            continue
        if x is None or not math.isfinite(float(y)):
            continue
        if gait_key in (None, "gait"):
            label = str((r.get(gait_key) if gait_key else None) or r.get("final_gait") or "all")
        else:
            label = f"{gait_key}={r.get(gait_key)}"
        out[label].append((float(x), float(y)))
    return out


def _draw(ax, series, param: str, metric: str, others: list[str]) -> None:
    for gait in sorted(series):
        pts = series[gait]
        colour = _COLOURS.get(gait)
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=12, alpha=0.45, color=colour)
        means = defaultdict(list)
        for x, y in pts:
            means[x].append(y)
        xs = sorted(means)
        ax.plot(
            xs, [sum(means[x]) / len(means[x]) for x in xs], "-o", ms=4, color=colour, label=gait
        )
    ax.set_xlabel(param)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    if others:
        ax.set_title(f"line: mean over {', '.join(others)}; dots: cases", fontsize=8)


def plot_all(rows: list[dict], params: list[str], metrics: tuple[str, ...], out_dir: Path):
    """plots/<metric>-vs-<param>.png for each pair, and overview.png with them all."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gait_key = series_key(rows, params)
    xs = numeric_params(rows, params)
    metrics = tuple(m for m in metrics if any(isinstance(r.get(m), int | float) for r in rows))
    if not xs or not metrics:
        return []
    plots = out_dir / "plots"
    plots.mkdir(exist_ok=True)
    written = []
    for m in metrics:
        for p in xs:
            fig, ax = plt.subplots(figsize=(5, 3.6), dpi=_DPI)
            _draw(ax, _series(rows, p, m, gait_key), p, m, [o for o in xs if o != p])
            ax.legend(fontsize=8)
            fig.tight_layout()
            path = plots / f"{m}-vs-{p}.png"
            fig.savefig(path)
            plt.close(fig)
            written.append(path)
    fig, axes = plt.subplots(
        len(metrics), len(xs), figsize=(4.2 * len(xs), 3.0 * len(metrics)), dpi=_DPI, squeeze=False
    )
    for i, m in enumerate(metrics):
        for j, p in enumerate(xs):
            _draw(axes[i][j], _series(rows, p, m, gait_key), p, m, [o for o in xs if o != p])
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    overview = out_dir / "overview.png"
    fig.savefig(overview)
    plt.close(fig)
    return [overview, *written]
