"""Tables and figures rebuilt from the results database (``v2w leaderboard``).

    >>> from leaderboards.build import build, wilson_interval
    >>> build("results.db", "my_board")          # doctest: +SKIP

Layout of this folder (the committed board), code apart from what it generates:

* top level: the code (``build.py``, ``paired.py``, ``rerender.py``, ``splice.py``; ``tables_api.py``, the
  one table model and writer; ``study_tables.py`` and ``ladder.py``, the study scripts' tables;
  ``rebuild.py``, which rebuilds those from the committed sources) and its hand-written
  inputs (``reference.yaml``, the paper's rows; ``*_causes.md``, the failure notes the expert scripts copy
  into their tables; ``REPRODUCTION.md``, the report on the studies);
* ``tables/``: every generated table and page (``.md``, ``.tex``, ``.csv``, ``.json``, ``LEADERBOARD.md``,
  ``index.html``, ``runs.html``), written by ``v2w leaderboard`` and the ``benchmarks/`` scripts;
* ``figures/``: every generated image (the pages in ``tables/`` link to them as ``../figures/``);
* ``databases/``: the committed results databases (``experts_*.db``). They get their own folder because
  they are neither code nor a rebuild's output: they are the measured episodes that the expert tables are
  counted from and that ``--with-shipped`` adds to a board, shipped as package data. A rebuild of
  ``tables/`` never writes them, and a database is not a table a reader opens. ``databases/studies/`` holds
  copies of the ladder studies' ``results.db`` that their tables are rebuilt from (not shipped rows).

``v2w leaderboard --rebuild-studies --check`` rebuilds every study table from the committed result files
(``tables/*.json``, ``tables/*.meta.json``) and databases and compares it byte for byte with the committed
one; the tables whose source is gone are listed in :data:`leaderboards.rebuild.FROZEN`.

Any board ``v2w leaderboard --out DIR`` writes has the same ``DIR/tables/`` and ``DIR/figures/``
(:func:`leaderboards.build.board_layout`).
"""
