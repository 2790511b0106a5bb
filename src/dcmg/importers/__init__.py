"""Network import: MATPOWER case files and pandapower networks into dcmg case files.

MATPOWER ``.m`` files are parsed as data, never executed: the ``mpc.baseMVA``, ``mpc.bus``,
``mpc.branch`` and ``mpc.gen`` tables are read; the two unit-conversion idioms MATPOWER's
distribution cases use (branch impedances in ohms divided by ``Vbase^2 / Sbase``, loads in kW
divided by ``1e3``) are recognized textually; any other statement that modifies ``mpc`` is an error
(name the units with ``branch_units`` / ``load_units`` instead).

The AC-to-DC conversion is the paper's (docs/model.md, Completion of the IEEE 33-bus case):
``G_k = sqrt(P_k^2 + Q_k^2) / V_n^2``, ``R_line = R``, ``L_line = X / (2 pi f)``, no
constant-current loads; only in-service branches are kept. DG placement, ratings
(``I_rated = S / V_n``), filters, bus capacitances and the communication graph are options.

Buses keep the source's own identifiers: MATPOWER bus number ``BUS_I`` k and pandapower bus index
k (``net.bus.index``) both become bus ``B{k}``, and a DG is placed by that identifier. A DG filter
not given is sized per unit of the DG (:func:`dg_filter`: 0.5 % of its base impedance
``V_n / I_rated``, ``L / R`` = 2 ms), so that it drops the same share of the voltage on a 400 V
feeder as on a 12.66 kV one.

Modules: :mod:`.feeder` (the feeder read and DG filters), :mod:`.matpower`, :mod:`.pandapower`,
:mod:`.case` (a feeder made into a case file).
"""

from .case import check_zip_shares, comm_links, feeder_to_raw, import_case, parse_dg, write_case
from .feeder import DG_FILTER_L_OVER_R, DG_FILTER_R_PU, FEEDER_CONTROLLER, Feeder, dg_filter
from .matpower import read_matpower
from .pandapower import PANDAPOWER_MAX_BYTES, PANDAPOWER_MAX_ROWS, from_pandapower, read_pandapower_json

__all__ = ["DG_FILTER_L_OVER_R", "DG_FILTER_R_PU", "FEEDER_CONTROLLER", "Feeder",
           "PANDAPOWER_MAX_BYTES", "PANDAPOWER_MAX_ROWS", "check_zip_shares", "comm_links",
           "dg_filter", "feeder_to_raw", "from_pandapower", "import_case", "parse_dg",
           "read_matpower", "read_pandapower_json", "write_case"]
