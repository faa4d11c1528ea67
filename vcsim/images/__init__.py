"""Images as vcsim holds them -- linear radiance, float (h, w) or (h, w, 3), row 0 at the top:
file I/O (:mod:`~vcsim.images.io`: EXR for every float image, sRGB PNG at the boundary), the
built-in targets (:mod:`~vcsim.images.targets`), the pattern helpers (:mod:`~vcsim.images.patterns`)
and the metrics every result is judged by (:mod:`~vcsim.images.metrics`)."""
