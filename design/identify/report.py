"""The identification report: Bode overlay, residual and validation tables, intervals, choice."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swashlab.design.identify.response import Structure
from swashlab.design.identify.run import Identification
from swashlab.design.records import save_figure_atomic

__all__ = ["report_text", "write_bode_figure"]


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _table(headers: list[str], rows: list[list[str]]) -> list[str]:
    return [_row(headers), _row(["---"] * len(headers)), *(_row(r) for r in rows), ""]


def _points(outcome: Identification, which: str) -> list[str]:
    data = outcome.fit_data if which == "fit" else outcome.validation_data
    if data is None:
        return ["(no validation points)", ""]
    best = outcome.best
    default = outcome.default_error_fit if which == "fit" else outcome.default_error_validation
    ident = best.fit_error if which == "fit" else best.validation_error
    rows = []
    for i, name in enumerate(data.names):
        rows.append(
            [
                name,
                f"{data.frequency_hz[i]:.3f}",
                f"{data.amplitude_db[i]:.2f} / {data.phase_lag_deg[i]:.2f}",
                f"{default[0, i]:+.3f} / {default[1, i]:+.2f}",
                f"{ident[0, i]:+.3f} / {ident[1, i]:+.2f}",
            ]
        )
    return _table(
        ["test", "f [Hz]", "bench dB / ° lag", "default − bench", "identified − bench"], rows
    )


def report_text(outcome: Identification, figure_name: str) -> str:
    """The Markdown report of an identification."""
    spec = outcome.spec
    best = outcome.best
    fit = best.fit
    lines = [
        f"# Identification `{spec.identify.name}`",
        "",
        spec.identify.description.strip(),
        "",
        f"Model: {spec.model.kind}, linear hydraulics at null; fitted on "
        f"{', '.join(outcome.fit_data.names)} ({Path(outcome.fit_data.path).name}, sha256 "
        f"{outcome.fit_data.sha256[:12]}…)"
        + (
            f"; validation points {', '.join(outcome.validation_data.names)}, never fitted."
            if outcome.validation_data
            else "."
        ),
        "",
        f"![Bode overlay]({figure_name})",
        "",
        "## Candidate structures",
        "",
    ]
    rows = []
    for i, c in enumerate(outcome.candidates):
        f = c.fit
        val = "—" if c.validation_rss is None else f"{c.validation_rss:.3g}"
        worst_val = "—"
        if c.validation_error is not None:
            worst_val = (
                f"{np.abs(c.validation_error[0]).max():.3f} / "
                f"{np.abs(c.validation_error[1]).max():.2f}"
            )
        rows.append(
            [
                ("**" + f.structure.label + "**") if i == outcome.selected else f.structure.label,
                "yes" if f.structure.in_loop else "no",
                str(f.k),
                f"{f.rss:.3g}",
                f"{f.aic:.2f}",
                f"{f.bic:.2f}",
                val,
                f"{np.abs(c.fit_error[0]).max():.3f} / {np.abs(c.fit_error[1]).max():.2f}",
                worst_val,
                f"{f.condition:.3g}",
                f"{f.status} ({f.starts_at_best}/{f.starts} starts)",
            ]
        )
    lines += _table(
        [
            "additions",
            "in loop",
            "k",
            "RSS (weighted)",
            "AIC",
            "BIC",
            "validation RSS",
            "max fit error dB / °",
            "max validation error dB / °",
            "cond(J)",
            "IPOPT",
        ],
        rows,
    )
    by_aic = int(np.argmin([c.fit.aic for c in outcome.candidates]))
    by_bic = int(np.argmin([c.fit.bic for c in outcome.candidates]))
    rule = spec.identify.selection
    lines.append(
        f"Selected by `{rule}`: **{fit.structure.label}**. "
        f"AIC prefers {outcome.candidates[by_aic].fit.structure.label}, "
        f"BIC prefers {outcome.candidates[by_bic].fit.structure.label}."
    )
    if rule == "validation" and outcome.validation_data is not None:
        lines.append(
            "The validation points chose the structure, so they no longer test it "
            "independently; a new bench test (`--next-tests`) would."
        )
    lines += ["", "## Fitted points", "", *_points(outcome, "fit"), "## Validation points", ""]
    lines += _points(outcome, "validation")
    lines += ["## Identified values (95 % intervals, Gauss–Newton, t with n − k dof)", ""]
    rows = [
        [
            p.name,
            f"{fit.values[p.name]:.6g}",
            p.unit,
            f"[{fit.intervals[p.name][0]:.6g}, {fit.intervals[p.name][1]:.6g}]",
        ]
        for p in fit.structure.free
    ]
    lines += _table(["parameter", "value", "unit", "95 % interval"], rows)
    names = list(fit.structure.names)
    corr_rows = [[n, *(f"{v:+.3f}" for v in fit.correlation[i])] for i, n in enumerate(names)]
    lines += ["Correlation:", "", *_table(["", *names], corr_rows)]
    if outcome.proposals:
        lines += ["## Next bench tests (greedy D-optimal)", ""]
        rows = [
            [
                str(i + 1),
                t.kind,
                "—" if t.kind == "step" else f"{t.frequency_hz:.3f}",
                f"±{100 * t.amplitude_m:.1f} cm",
                "; ".join(f"{k} [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in t.intervals.items()),
            ]
            for i, t in enumerate(outcome.proposals)
        ]
        header = ["#", "test", "f [Hz]", "amplitude", "predicted 95 % intervals after it"]
        lines += _table(header, rows)
    return "\n".join(lines) + "\n"


def write_bode_figure(outcome: Identification, path: Path) -> Path:
    """Bode overlay: bench points (fitted filled, validation open), default and identified."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = [outcome.fit_data] + ([outcome.validation_data] if outcome.validation_data else [])
    f_all = np.concatenate([d.frequency_hz for d in data])
    grid = np.geomspace(f_all.min() / 2, f_all.max() * 2, 200)
    best = outcome.best.fit
    default = Structure(best.structure.kind, outcome.base, (), ()).bode(np.zeros(0), grid)
    ident = best.structure.bode(best.theta, grid)
    fig, (ax_a, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 5.6))
    for ax, row, unit in ((ax_a, 0, "amplitude [dB]"), (ax_p, 1, "phase lag [°]")):
        ax.semilogx(grid, default[row], "--", color="0.5", label="default model")
        ax.semilogx(grid, ident[row], "-", color="C0", label=f"identified ({best.structure.label})")
        for d, style, label in zip(
            data, ("o", "s"), ("bench, fitted", "bench, validation"), strict=False
        ):
            values = d.amplitude_db if row == 0 else d.phase_lag_deg
            ax.semilogx(
                d.frequency_hz,
                values,
                style,
                color="C3",
                mfc="C3" if style == "o" else "none",
                label=label,
            )
        ax.set_ylabel(unit)
        ax.grid(True, which="both", alpha=0.3)
    ax_p.set_xlabel("frequency [Hz]")
    ax_a.legend(fontsize=8)
    fig.tight_layout()
    return save_figure_atomic(fig, path)
