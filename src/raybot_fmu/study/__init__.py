"""Parameter studies on Dask (docs/studies.md).

Two layers in one package: `engine` (runs on Dask: a Run is a function of a vehicle document, dotted-key
overrides and settings), `table` (the Parquet/CSV results) and `design` (grid and sample) sit below the
experiments and the CIL runner, which use the engine; `kinds`, `command` (`raybot-fmu study`) and `plot`
(`raybot-fmu plot`) sit above them, beside the CLI.
"""
