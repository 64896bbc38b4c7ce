"""Studies: every controller side by side on a population of virtual users (issue 17).

A study is a set of scenarios: a matrix of controllers (a built-in scenario or a scenario file, each with its
settings) x a population of virtual users (distributions over the user's parameters, sampled with
:mod:`scipy.stats.qmc`, or a table of measured users) x replicates (seeds). Its parts, one idea each:

- :mod:`smartgym.studies.schema`: the study file (``STUDY.toml``), validated once, at the edge, with the scenario's
  error style (:class:`smartgym.scenarios.ScenarioError` naming the key);
- :mod:`smartgym.studies.population`: the users, a pure function of the population table and the study's seed;
- :mod:`smartgym.studies.cases`: the cases, each a validated scenario that ``smartgym run`` runs alone, with an id
  and a seed that do not depend on the order or the backend;
- :mod:`smartgym.studies.run`: the cases not yet finished, on this process, local processes or Dask;
- :mod:`smartgym.studies.dataset`: one row per case (:mod:`smartgym.studies.metrics`) in a Parquet dataset, and the
  thinned time series when the study keeps them;
- :mod:`smartgym.studies.report`: the league (HTML and Markdown).

The worked example is examples/studies/league.toml (docs/studies.md). Not met: the speed target of 1,000 users x
300 s of crank-part2 within 5 minutes on two cores (358 s: the cases' compiled loop, benchmarks/README.md).
"""
