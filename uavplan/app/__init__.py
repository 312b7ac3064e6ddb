"""uavplan.app — the application layer: the command line and everything that runs whole jobs.

:mod:`.cli` parses and dispatches to :mod:`.commands` (one module per command, imported when it
runs); :mod:`.pipeline` is plan -> export -> check in memory with its staged files, used by
``plan``, ``sweep``, ``bench`` and the benchmarks; :mod:`.options` turns options into library
objects, :mod:`.summary` formats what is printed, :mod:`.plots` draws every figure;
:mod:`.sweep`, :mod:`.reproduce`, :mod:`.paper_figures` and :mod:`.bench` run studies.

Layer: the top.  The only part of ``uavplan`` that imports :mod:`mission_io` or :mod:`sim`.
"""
