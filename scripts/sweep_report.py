"""The report page of a parameter study (scripts/sweep.py): the metrics against the swept
parameters (a scatter per parameter, box plots per level where a parameter has few levels,
a heat map over each pair of parameters), the ratio of one controller's peak error to
another's where the study asks for it, and the table of every case."""

from __future__ import annotations

import html
import itertools
import math
from pathlib import Path

import numpy as np

import study as studies

BOX_LEVELS = 12  # a parameter with at most this many distinct values gets box plots per level
HEAT_BINS = 6  # cells per axis of a heat map over sampled (not gridded) parameters
PAPER_RATIO = 0.47  # the paper's peak error of network + DOB over adaptive alone


def write(out: Path, study: studies.Study, rows: list[dict]) -> Path:
    """Writes out/index.html and its PNGs from the metrics table's rows."""
    import matplotlib

    matplotlib.use("Agg")
    params = [p for p in study.parameters if _numeric(rows, p)]
    groups = group_factors(study)
    metrics = [m for m in study.report_metrics if any(m in r for r in rows)]
    figures = []
    for p in params:
        figures.append(scatter(out, rows, p, metrics, groups))
        if len({r[p] for r in rows}) <= BOX_LEVELS:
            figures.append(boxes(out, rows, p, metrics, groups))
    for p, q in itertools.combinations(params, 2):
        figures += [heat_map(out, rows, p, q, m, groups) for m in metrics[:1]]
    factors = [f"system.{k}" for k in studies.SYSTEM_FACTORS] + list(study.parameters)
    pairs = ratio_rows(rows, study.ratio, factors) if study.ratio else []
    if pairs:
        figures += [ratio_plot(out, pairs, p, study.ratio, groups) for p in params]
    page = out / "index.html"
    page.write_text(_page(study, rows, params, groups, metrics, figures, pairs))
    return page


def group_factors(study: studies.Study) -> list[str]:
    """The system's factors with more than one value: each combination is a group of its own
    in every plot (lab9 and orbit9 do not share a scale)."""
    return [f"system.{k}" for k in studies.SYSTEM_FACTORS if len(study.system[k]) > 1]


def _numeric(rows: list[dict], name: str) -> bool:
    return all(isinstance(r.get(name), (int, float)) and not isinstance(r.get(name), bool) for r in rows)


def _groups(rows: list[dict], factors: list[str]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for r in rows:
        out.setdefault(" ".join(str(r[f]) for f in factors) or "all", []).append(r)
    return out


def _value(r: dict, metric: str) -> float:
    v = r.get(metric)
    return float(v) if isinstance(v, (int, float)) and v is not None else float("nan")


def _grid(n: int):
    import matplotlib.pyplot as plt

    cols = min(n, 4)
    fig, axes = plt.subplots(math.ceil(n / cols), cols, figsize=(4 * cols, 3.2 * math.ceil(n / cols)), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def _save(fig, path: Path) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path.name


def scatter(out: Path, rows, p: str, metrics: list[str], groups: list[str]) -> str:
    """Every case's metrics against parameter p, one colour per group; a failed case is
    marked at the bottom of each panel."""
    fig, axes = _grid(len(metrics))
    for ax, m in zip(axes, metrics):
        for label, members in _groups(rows, groups).items():
            ok = [r for r in members if not r["failure"]]
            ax.plot([r[p] for r in ok], [_value(r, m) for r in ok], "o", ms=4, alpha=0.8, label=label)
            bad = [r[p] for r in members if r["failure"]]
            if bad:
                ax.plot(bad, [0.0] * len(bad), "x", color="red", label=f"{label}: failed")
        ax.set_xlabel(p)
        ax.set_ylabel(m)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"metrics against {p}")
    return _save(fig, out / f"scatter_{_file(p)}.png")


def boxes(out: Path, rows, p: str, metrics: list[str], groups: list[str]) -> str:
    """Per level of p, a box of each group's metric over the other parameters' values."""
    levels = sorted({r[p] for r in rows})
    by_group = _groups(rows, groups)
    width = 0.8 / len(by_group)
    fig, axes = _grid(len(metrics))
    for ax, m in zip(axes, metrics):
        for g, (label, members) in enumerate(by_group.items()):
            data = [[v for r in members if r[p] == level and np.isfinite(v := _value(r, m))] for level in levels]
            positions = [i + (g - (len(by_group) - 1) / 2) * width for i in range(len(levels))]
            kept = [(d, x) for d, x in zip(data, positions) if d]
            if kept:
                box = ax.boxplot([d for d, _ in kept], positions=[x for _, x in kept], widths=width * 0.9,
                                 patch_artist=True, manage_ticks=False)
                for patch in box["boxes"]:
                    patch.set_facecolor(f"C{g}")
                ax.plot([], [], "s", color=f"C{g}", label=label)
        ax.set_xticks(range(len(levels)), [f"{v:.3g}" for v in levels], fontsize=7)
        ax.set_xlabel(p)
        ax.set_ylabel(m)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"metrics per level of {p}")
    return _save(fig, out / f"boxes_{_file(p)}.png")


def _cells(values: list[float]) -> tuple[np.ndarray, list[str]]:
    """Each value's cell index and the cells' labels: the distinct values if they are few
    (a grid), else HEAT_BINS quantile bins."""
    distinct = sorted(set(values))
    if len(distinct) <= BOX_LEVELS:
        return np.array([distinct.index(v) for v in values]), [f"{v:.3g}" for v in distinct]
    edges = np.quantile(values, np.linspace(0, 1, HEAT_BINS + 1))
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, HEAT_BINS - 1)
    return index, [f"{a:.3g}-{b:.3g}" for a, b in zip(edges[:-1], edges[1:])]


def heat_map(out: Path, rows, p: str, q: str, m: str, groups: list[str]) -> str:
    """The mean of metric m over each cell of parameters p and q, one panel per group."""
    import matplotlib.pyplot as plt

    by_group = _groups(rows, groups)
    fig, axes = plt.subplots(1, len(by_group), figsize=(4.5 * len(by_group), 3.8), squeeze=False)
    for ax, (label, members) in zip(axes[0], by_group.items()):
        ip, lp = _cells([r[p] for r in members])
        iq, lq = _cells([r[q] for r in members])
        total, count = np.zeros((len(lq), len(lp))), np.zeros((len(lq), len(lp)))
        for a, b, r in zip(ip, iq, members):
            if np.isfinite(v := _value(r, m)):
                total[b, a] += v
                count[b, a] += 1
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        image = ax.imshow(mean, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(lp)), lp, fontsize=7, rotation=30)
        ax.set_yticks(range(len(lq)), lq, fontsize=7)
        ax.set_xlabel(p)
        ax.set_ylabel(q)
        ax.set_title(label, fontsize=9)
        fig.colorbar(image, ax=ax, label=m)
    fig.suptitle(f"{m} over {p} and {q} (mean per cell)")
    return _save(fig, out / f"heat_{_file(p)}_{_file(q)}_{_file(m)}.png")


def ratio_rows(rows: list[dict], ratio: list[str], factors: list[str]) -> list[dict]:
    """For every case of controller ratio[0], its peak error x and y over that of the case of
    controller ratio[1] with every other factor equal (None where either is unbounded or the
    baseline's error is below 1 um)."""
    numerator, denominator = ratio
    others = [k for k in factors if k != "system.controller"]
    base = {tuple(r[k] for k in others): r for r in rows if r["system.controller"] == denominator}
    out = []
    for r in rows:
        b = base.get(tuple(r[k] for k in others))
        if r["system.controller"] != numerator or b is None:
            continue
        usable = r["bounded"] and b["bounded"]
        pair = {k: r[k] for k in others}
        for axis in "xy":
            top, bottom = r[f"peak_{axis}_mm"], b[f"peak_{axis}_mm"]
            pair[f"ratio_{axis}"] = top / bottom if usable and bottom > 1e-3 else None
            pair[f"{numerator}_{axis}_mm"], pair[f"{denominator}_{axis}_mm"] = top, bottom
        out.append(pair)
    return out


def ratio_plot(out: Path, pairs: list[dict], p: str, ratio: list[str], groups: list[str]) -> str:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, axis in zip(axes, "xy"):
        for label, members in _groups(pairs, [g for g in groups if g != "system.controller"]).items():
            members = sorted(members, key=lambda r: r[p])
            ax.plot([r[p] for r in members], [np.nan if r[f"ratio_{axis}"] is None else r[f"ratio_{axis}"]
                                              for r in members], "o-", label=label)
        ax.axhline(PAPER_RATIO, color="k", lw=0.8, ls="--", label=f"the paper: {PAPER_RATIO}")
        ax.set_xlabel(p)
        ax.set_ylabel(f"peak {axis} error, {ratio[0]} / {ratio[1]}")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"the paper's ratio against {p}")
    return _save(fig, out / f"ratio_{_file(p)}.png")


def _file(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "nan" if not np.isfinite(v) else f"{v:.4g}"
    if isinstance(v, str) and "\n" in v:
        # a failure: what failed (the first line) and what the FMU said last
        lines = [line for line in v.splitlines() if line.strip()]
        return html.escape(f"{lines[0]} ... {lines[-1]}")
    return html.escape(str(v))


def _table(rows: list[dict], columns: list[str]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{_cell(r.get(c))}</td>" for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _page(study, rows, params, groups, metrics, figures, pairs) -> str:
    failed = sum(1 for r in rows if r["failure"])
    columns = ["case", *groups, *study.parameters, "bounded", *metrics, "wall_s", "failure"]
    ratio = ""
    if pairs:
        keys = [k for k in pairs[0] if not k.startswith("ratio_")]
        ratio = (f"<h2>{html.escape(study.ratio[0])} over {html.escape(study.ratio[1])}</h2>"
                 f"<p>Peak end-effector error of {html.escape(study.ratio[0])} over that of "
                 f"{html.escape(study.ratio[1])} at the same factors (the paper: {PAPER_RATIO}).</p>"
                 + _table(pairs, [k for k in keys if k.startswith("system.") or k in params]
                          + ["ratio_x", "ratio_y"] + [k for k in keys if k.endswith("_mm")]))
    images = "".join(f'<img src="{html.escape(f)}" alt="{html.escape(f)}">' for f in figures)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>flexarm-fmu study: {html.escape(study.name)}</title>
<style>body{{font-family:sans-serif;max-width:1600px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0;font-size:80%}}td,th{{border:1px solid #aaa;padding:2px 6px;text-align:right}}
img{{max-width:100%;display:block;margin:1em 0}}pre{{background:#f4f4f4;padding:0.5em}}</style></head><body>
<h1>Study {html.escape(study.name)}</h1>
<p>{len(rows)} cases ({html.escape(study.design)}), {failed} failed. Every metric of every case is in
metrics.parquet beside this page; the kept signals in signals/. End-effector errors in mm.</p>
<pre>{html.escape(study.text)}</pre>
{ratio}
<h2>Plots</h2>{images}
<h2>Cases</h2>{_table(rows, columns)}
</body></html>
"""
