"""The one executor for long runs (benchmarks, sweeps, the paper's reproduction, fleets).

In-process by default (``local``); on Ray for a local or an existing cluster (``ray``,
``ray://HOST:PORT``, ``HOST:PORT``). The unit of work is a continual stream (its bank carries
over: ``labconsole.experiments.streams.StreamUnit``, or :class:`FnStreamUnit`) or an independent
trial (:class:`TrialUnit`); any object with the :class:`Unit` surface runs too. The executor
knows no experiment: the experiments build units and hand them to it. See docs/cluster.md.
"""

from labconsole.cluster.executor import ClusterError, Executor, LocalExecutor, RowEvent, UnitResult
from labconsole.cluster.flags import MODES, add_cluster_argument, check_cluster, open_executor
from labconsole.cluster.units import FnStreamUnit, Row, TrialUnit, Unit

__all__ = ["open_executor", "Executor", "LocalExecutor", "RowEvent", "UnitResult", "ClusterError", "MODES", "check_cluster",
           "add_cluster_argument", "Unit", "Row", "TrialUnit", "FnStreamUnit"]
