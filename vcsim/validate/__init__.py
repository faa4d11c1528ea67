"""The validation half of vcsim: Mitsuba photographs of the hardware checked against the analytic
model's predictions (:mod:`~vcsim.validate.run`, ``vcsim validate``), the one-page report of such
a run (:mod:`~vcsim.validate.report`), CI image regression against committed references
(:mod:`~vcsim.validate.regress`, ``vcsim regress``) and JUnit XML for CI systems
(:mod:`~vcsim.validate.junit`)."""

from vcsim.validate.run import (
    CASES,
    diffraction_gap,
    run_validation,
    write_validation,
    write_validation_junit,
)

__all__ = ["CASES", "diffraction_gap", "run_validation", "write_validation",
           "write_validation_junit"]
