"""All drawing, one module per family of figures: :mod:`.style` (backend, colours, keys),
:mod:`.runs` (trajectories, equilibria, comparisons), :mod:`.stability` (certificate, eigenvalues,
sweeps, delays, probe) and :mod:`.study` (study plots) draw with matplotlib; :mod:`.interactive`
draws their interactive counterparts with plotly, and :mod:`.web` decimates time series and writes
pages with plotly.js in once. The result objects call these
functions lazily from their ``plot`` methods; nothing here imports an analysis."""

from .interactive import comparison_figure, study_figure, sweep_figure, trajectory_figure, trajectory_panels
from .runs import (
    COMPARE_QUANTITIES,
    PANELS,
    comparison_series,
    draw_panel,
    panel_series,
    plot_comparison,
    plot_equilibrium,
    plot_trajectory,
)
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
from .web import BINS, LAZY_SCRIPT, UNITS_MAX, decimate, lazy_figure, page, page_limit, plotly_js, write_page

__all__ = [
    "BINS", "LAZY_SCRIPT", "UNITS_MAX", "comparison_figure", "comparison_series", "decimate",
    "lazy_figure", "page", "page_limit", "plotly_js",
    "panel_series", "study_figure", "sweep_figure", "trajectory_figure", "trajectory_panels",
    "write_page",
    "COMPARE_QUANTITIES", "HEAT_TICKS", "LEGEND_MAX", "PANELS", "SYMBOLS", "UNIT_CMAP", "ZOOM",
    "draw_panel", "mark_negligible", "path_label", "plot_certificate", "plot_comparison",
    "plot_converter_sweep", "plot_cpl_sweep", "plot_delay_margin", "plot_delay_modes",
    "plot_eigen", "plot_equilibrium", "plot_monotonicity_grid", "plot_not_applicable",
    "plot_probe", "plot_study", "plot_sweep", "plot_trajectory", "plot_tune", "plt", "show_time_ticks",
    "unit_colors", "unit_key",
]
