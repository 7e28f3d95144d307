"""Evaluation on the MODS, MODD2 and LaRS protocols, behind one interface
(``wasr.evaluate``, from :mod:`wasr.evaluation.protocol`)::

    evaluation = wasr.evaluate("mods", dataset, predictions, wasr.ModsOptions(workers=2))
    evaluation.summary.scores.obstacles.f1, evaluation.frames[0].edge_error
    write_report(evaluation, out)          # summary.json, frames.csv, sequences.csv

Each protocol keeps its per-frame kernel (``mods.py``, ``modd2.py``, ``lars.py``) and its
dataset runner (``mods_dataset.py``, ``evaluate_modd2``, ``evaluate_lars``); ``options.py``
holds the options of each, ``summary.py`` the typed results and ``report.py`` writes them.
"""
