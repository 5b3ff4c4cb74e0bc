"""The study layer: study files, batches of cases (cached, in parallel), the main study's steps,
and the files and reports they write.

- :mod:`~hbtool.study.spec`: a study file checked and expanded into cases (:class:`Study`);
- :mod:`~hbtool.study.batch`: tasks run in a process pool or on a dask cluster, cached by key;
- :mod:`~hbtool.study.tasks`: the picklable task functions (a sweep, the modes);
- :mod:`~hbtool.study.ranking`: the finished sweeps on a common grid, and the design ranking;
- :mod:`~hbtool.study.steps`: the steps of the main study (each writes its files);
- :mod:`~hbtool.study.run`: :func:`run_study` and :func:`run_design_study`.

With the CLI, this is the only layer that writes files.
"""

from hbtool.study.run import DesignStudyResult, run_design_study, run_study
from hbtool.study.spec import Study, default_study, load_study, parse_study

__all__ = ["DesignStudyResult", "Study", "default_study", "load_study", "parse_study", "run_design_study", "run_study"]
