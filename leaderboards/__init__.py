"""Tables and figures rebuilt from the results database (``v2w leaderboard``).

    >>> from leaderboards.build import build, wilson_interval
    >>> build("results.db", "leaderboards")          # doctest: +SKIP
"""
