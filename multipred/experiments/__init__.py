"""The paper's experiments as code: profiles, the resumable runner, evaluation and the report.

``reproduce(suite, profile, out)`` runs everything (``multipred reproduce`` on the command line);
``combine_runs(out, runs)`` writes the report over seeds of runs made separately
(``multipred combine``); ``RunResults(out)`` reads what a run left, for notebooks.
"""

from multipred.experiments.combine import combine_runs
from multipred.experiments.profiles import PAPER, PROFILES, QUICK, Profile, get_profile
from multipred.experiments.results import RunResults, notebook_run
from multipred.experiments.runner import reproduce

__all__ = ["PAPER", "PROFILES", "QUICK", "Profile", "RunResults", "combine_runs", "get_profile",
           "notebook_run", "reproduce"]
