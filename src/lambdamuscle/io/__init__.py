"""Outputs: XDMF field series for ParaView, CSV tables, checkpoints, progress."""

from lambdamuscle._lazy import lazy_exports, names_from

_EXPORTS = {
    **names_from("lambdamuscle.io.xdmf", "XdmfSeries"),
    **names_from("lambdamuscle.io.csv_table", "CsvTable"),
    **names_from("lambdamuscle.io.checkpoint", "write_checkpoint", "read_checkpoint",
                 "latest_checkpoint", "CheckpointError"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
