"""What every part of vcsim uses and no physics: the one safe writer (:mod:`~vcsim.util.outputs`),
the memory guard (:mod:`~vcsim.util.memory`), progress bars (:mod:`~vcsim.util.progress`) and
task sweeps on Dask (:mod:`~vcsim.util.sweep`)."""
