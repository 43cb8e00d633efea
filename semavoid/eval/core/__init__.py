"""The benchmark core of ``semavoid-eval``: the registry of benchmarks and their results (:mod:`.registry`), the
feature cache every benchmark reads (:mod:`.cache`) and the reports and comparison tables (:mod:`.report`)."""
