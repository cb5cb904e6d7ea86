"""The studies: one run (streamed, interruptible, checkpointed), compare/sweep/reproduce, the study engine, Monte Carlo and the local or Dask parallel back-ends."""
