"""Analysis of a sweep's runs: statistics (:mod:`.stats`), loading and aligning curves (:mod:`.curves`), the
report's tables (:mod:`.report`) and plots (:mod:`.plots`)."""
