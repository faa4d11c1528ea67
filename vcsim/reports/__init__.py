"""What people read: the analytic quick look (:mod:`~vcsim.reports.demo`), the eye's report and
PSFs (:mod:`~vcsim.reports.eye`), and the one matplotlib set-up every chart uses
(:mod:`~vcsim.reports.plotting`)."""
