"""Speed claims are benchmarks, timed side by side in one run: ``vcsim bench solve`` (the seed's
pipeline against ours, :mod:`~vcsim.bench.solve`), ``bench operator`` (:mod:`~vcsim.bench.operator`),
``bench render`` (render noise against samples and seconds, the model variants' errors,
:mod:`~vcsim.bench.render`) and ``bench eye`` (each eye model's cost and accuracy,
:mod:`~vcsim.bench.eye`)."""
