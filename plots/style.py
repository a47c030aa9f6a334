"""Shared look of the figures: rcParams for a 3.5 in paper column, method colours/labels, ``save``."""
from __future__ import annotations

from pathlib import Path

COLUMN_IN = 3.5
"""Width of one paper column, inches."""
HEIGHT_IN = 2.4
"""Default figure height, inches."""

RC = {
    "figure.figsize": (COLUMN_IN, HEIGHT_IN),
    "figure.dpi": 100,
    "figure.constrained_layout.use": True,
    "figure.constrained_layout.h_pad": 0.02,
    "figure.constrained_layout.w_pad": 0.02,
    "savefig.dpi": 300,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.02,
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 7.5,
    "legend.title_fontsize": 8,
    "legend.frameon": False,
    "legend.handlelength": 1.6,
    "legend.borderaxespad": 0.3,
    "axes.linewidth": 0.6,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.35,
    "lines.linewidth": 1.2,
    "lines.markersize": 3.5,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "mathtext.fontset": "dejavusans",
}
"""rcParams of every figure (used through :func:`context`, so importing changes nothing)."""

BAND_ALPHA = 0.2
"""Opacity of the mean ± 95 % CI bands."""

METHOD_LABELS = {
    "rmappo": "RMAPPO",
    "gmappo": "GMAPPO",
    "fairness_all": r"Fairness$_\mathrm{All}$",
    "fairness_w": r"Fairness$_\mathrm{W}$",
    "fairness_p": r"Fairness$_\mathrm{P}$",
    "random": "Random",
    "optimization": "Optimisation ref.",
    "optimization_hover": "Optimisation ref. (hover)",
    "fairness_all_orbit": r"Fairness$_\mathrm{All}$ (orbit)",
    "rmappo_mean": "RMAPPO (set)",
    "rmappo_dynamic": "RMAPPO, churn-trained",
    "rmappo_static": "RMAPPO, static-trained",
    "rmappo_mean_retrained": "RMAPPO (set), at U",
    "rmappo_range": "RMAPPO (set), U ∈ [20, 80]",
    "fixed_alpha_0.3": r"fixed $\alpha$ = 0.3",
    "fixed_alpha_0.5": r"fixed $\alpha$ = 0.5",
    "fixed_alpha_0.7": r"fixed $\alpha$ = 0.7",
}
METHOD_COLORS = {
    "rmappo": "#d62728",
    "gmappo": "#1f77b4",
    "fairness_all": "#7f7f7f",
    "fairness_w": "#2ca02c",
    "fairness_p": "#ff7f0e",
    "random": "#8c564b",
    "optimization": "#000000",
    "optimization_hover": "#555555",
    "fairness_all_orbit": "#aaaaaa",
    "rmappo_mean": "#e377c2",
    "rmappo_dynamic": "#d62728",
    "rmappo_static": "#e377c2",
    "rmappo_mean_retrained": "#9467bd",
    "rmappo_range": "#bcbd22",
    "fixed_alpha_0.3": "#9467bd",
    "fixed_alpha_0.5": "#17becf",
    "fixed_alpha_0.7": "#bcbd22",
}
METHOD_STYLES = {"optimization": "--", "optimization_hover": "--", "fairness_all": "-.", "fairness_all_orbit": ":",
                 "random": ":", "rmappo_static": "--", "rmappo_mean_retrained": "--"}
METHOD_ORDER = ("rmappo", "rmappo_dynamic", "rmappo_static", "rmappo_mean", "rmappo_range", "gmappo", "fairness_w", "fairness_p", "fairness_all", "fixed_alpha_0.3",
                "fixed_alpha_0.5", "fixed_alpha_0.7", "random", "fairness_all_orbit", "optimization",
                "optimization_hover")

AGENT_LABELS = {
    "w_ul": r"Agent $\omega^\mathrm{ul}$",
    "w_dl": r"Agent $\omega^\mathrm{dl}$",
    "power": r"Agent $p$",
    "alpha": r"Agent $\alpha$",
    "move": r"Agent $L$",
    "gmappo": r"Agent$_\mathrm{G}$ (GMAPPO)",
}
AGENT_COLORS = {"w_ul": "#1f77b4", "w_dl": "#17becf", "power": "#ff7f0e", "alpha": "#2ca02c",
                "move": "#d62728", "gmappo": "#7f7f7f"}
_EXTRA = ("#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#393b79", "#637939")


def context():
    """``with style.context(): ...`` applies :data:`RC` to the figures created inside."""
    import matplotlib.pyplot as plt

    return plt.rc_context(RC)


def _fixed_alpha_value(method: str) -> str | None:
    return method[len("fixed_alpha_"):] if method.startswith("fixed_alpha_") else None


def method_label(method: str) -> str:
    if method in METHOD_LABELS:
        return METHOD_LABELS[method]
    alpha = _fixed_alpha_value(method)
    return rf"fixed $\alpha$ = {alpha}" if alpha is not None else method


def method_color(method: str) -> str:
    if method in METHOD_COLORS:
        return METHOD_COLORS[method]
    return _EXTRA[sum(map(ord, method)) % len(_EXTRA)]


def method_style(method: str) -> str:
    return METHOD_STYLES.get(method, "-")


def sort_methods(methods) -> list[str]:
    """Methods in the figures' order (known ones first, others alphabetically)."""
    known = {m: i for i, m in enumerate(METHOD_ORDER)}
    return sorted(set(methods), key=lambda m: (known.get(m, len(known)), m))


def agent_label(agent: str) -> str:
    return AGENT_LABELS.get(agent, agent)


def agent_color(agent: str) -> str:
    return AGENT_COLORS.get(agent, _EXTRA[sum(map(ord, agent)) % len(_EXTRA)])


def save(fig, out_dir, name: str) -> list[Path]:
    """Write ``fig`` as ``out_dir/name.png`` and ``out_dir/name.pdf``, close it, return both paths."""
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    for path in paths:
        fig.savefig(path)
    plt.close(fig)
    return paths
