"""All matplotlib drawing, one module per family of figures: :mod:`.style` (backend, colours,
keys), :mod:`.runs` (trajectories, equilibria, comparisons), :mod:`.stability` (certificate,
eigenvalues, sweeps, delays, probe) and :mod:`.study` (study plots). The result objects call these
functions lazily from their ``plot`` methods; nothing here imports an analysis."""

from .runs import COMPARE_QUANTITIES, PANELS, draw_panel, plot_comparison, plot_equilibrium, plot_trajectory
from .stability import (
    SYMBOLS,
    ZOOM,
    path_label,
    plot_certificate,
    plot_converter_sweep,
    plot_cpl_sweep,
    plot_delay_margin,
    plot_delay_modes,
    plot_eigen,
    plot_monotonicity_grid,
    plot_not_applicable,
    plot_probe,
    plot_sweep,
    plot_tune,
)
from .study import HEAT_TICKS, plot_study
from .style import LEGEND_MAX, UNIT_CMAP, mark_negligible, plt, show_time_ticks, unit_colors, unit_key

__all__ = [
    "COMPARE_QUANTITIES", "HEAT_TICKS", "LEGEND_MAX", "PANELS", "SYMBOLS", "UNIT_CMAP", "ZOOM",
    "draw_panel", "mark_negligible", "path_label", "plot_certificate", "plot_comparison",
    "plot_converter_sweep", "plot_cpl_sweep", "plot_delay_margin", "plot_delay_modes",
    "plot_eigen", "plot_equilibrium", "plot_monotonicity_grid", "plot_not_applicable",
    "plot_probe", "plot_study", "plot_sweep", "plot_trajectory", "plot_tune", "plt", "show_time_ticks",
    "unit_colors", "unit_key",
]
