"""Optical media: a homogeneous medium's refractive index against wavelength, and the named ones
a surface table may give as ``material`` (air, Schott N-BK7 and F2, the Navarro eye's media with
their dispersion).

References: Schott optical glass data sheets (Sellmeier coefficients); Navarro, Santamaria &
Bescos, JOSA A 2, 1273 (1985) (the eye's media, Eq. 15 and Tables 3-4); Atchison & Smith (2005).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from vcsim.errors import VcsimError
from vcsim.eyes.chromatic_aberration import check_wavelength_nm


class Material:
    """A homogeneous medium: refractive index as a function of wavelength (nm).

    Parameters
    ----------
    name : str
        Identifier (also the lookup key of :func:`get_material` once registered).
    index_fn : callable
        ``index_fn(wavelength_nm) -> float``.
    """

    __slots__ = ("name", "_fn")

    def __init__(self, name: str, index_fn: Callable[[float], float]):
        self.name = str(name)
        self._fn = index_fn

    def index(self, wavelength_nm: float) -> float:
        """Refractive index.

        Parameters
        ----------
        wavelength_nm : float

        Returns
        -------
        float
        """
        return float(self._fn(float(wavelength_nm)))

    @classmethod
    def constant(cls, n: float, name: str | None = None) -> Material:
        """A non-dispersive medium.

        Parameters
        ----------
        n : float
            Index (>= 1).
        name : str, optional

        Returns
        -------
        Material
        """
        n = float(n)
        if not (math.isfinite(n) and n >= 1.0):
            raise VcsimError(f"refractive index must be a finite number >= 1, not {n!r}")
        return cls(name or f"n={n:g}", lambda _nm, n=n: n)

    @classmethod
    def sellmeier(cls, name: str, b: Sequence[float], c_um2: Sequence[float]) -> Material:
        """Sellmeier glass ``n^2 = 1 + sum B_i L^2 / (L^2 - C_i)``.

        Parameters
        ----------
        name : str
        b : sequence of float
            B coefficients.
        c_um2 : sequence of float
            C coefficients in um^2 (L in um).

        Returns
        -------
        Material

        References
        ----------
        Schott optical glass data sheets (Sellmeier dispersion formula).
        """
        bb, cc = tuple(map(float, b)), tuple(map(float, c_um2))

        def fn(nm: float) -> float:
            l2 = (nm * 1e-3) ** 2
            return math.sqrt(1.0 + sum(bi * l2 / (l2 - ci) for bi, ci in zip(bb, cc)))

        return cls(name, fn)

    def __repr__(self) -> str:
        return f"Material({self.name!r})"


AIR = Material("air", lambda _nm: 1.0)
#: Schott N-BK7 and F2 Sellmeier coefficients (Schott optical glass data sheets).
N_BK7 = Material.sellmeier("N-BK7", (1.03961212, 0.231792344, 1.01046945),
                           (0.00600069867, 0.0200179144, 103.560653))
F2 = Material.sellmeier("F2", (1.34533359, 0.209073176, 0.937357162),
                        (0.00997743871, 0.0470450767, 111.886764))
_REGISTRY: dict[str, Material] = {"air": AIR, "vacuum": AIR, "n-bk7": N_BK7, "bk7": N_BK7, "f2": F2}


def register_material(material: Material) -> Material:
    """Make ``material`` available by (case-insensitive) name to :func:`get_material`.

    Parameters
    ----------
    material : Material

    Returns
    -------
    Material
        The same object.
    """
    _REGISTRY[material.name.lower()] = material
    return material


def get_material(spec) -> Material:
    """A :class:`Material` from a Material, a number (constant index) or a registered name.

    Parameters
    ----------
    spec : Material, float or str
        Names: ``air``, ``N-BK7``, ``F2``, ``navarro-cornea``, ``navarro-aqueous``, ``navarro-lens``,
        ``navarro-vitreous`` (the Navarro media with their dispersion, unaccommodated lens).

    Returns
    -------
    Material

    Raises
    ------
    VcsimError
        For an unknown name (one line).
    """
    if isinstance(spec, Material):
        return spec
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return Material.constant(spec)
    if isinstance(spec, str):
        key = spec.strip().lower()
        if key in _REGISTRY:
            return _REGISTRY[key]
        raise VcsimError(f"unknown material {spec!r} (known: {', '.join(sorted(_REGISTRY))})")
    raise VcsimError(f"a material must be a name or a refractive index, not {spec!r}")



# -- the Navarro eye's media ------------------------------------------------------------------------
#: Media indices at 365, 486.1, 656.3 and 1014 nm (Navarro 1985 Table 3).
NAVARRO_MEDIA = {
    "cornea": (1.3975, 1.3807, 1.37405, 1.3668),
    "aqueous": (1.3593, 1.3422, 1.3354, 1.3278),
    "lens": (1.4492, 1.42625, 1.4175, 1.4097),
    "vitreous": (1.3565, 1.3407, 1.3341, 1.3273),
}
#: Herzberger-type coefficients (A0, A1, P, R) of a1..a4 (Navarro 1985; Atchison & Smith 2005).
HERZBERGER = np.array([
    [0.66147196, -0.40352796, -0.28046790, 0.03385979],
    [-4.20146383, 2.73508956, 1.50543784, -0.11593235],
    [6.29834237, -4.69409935, -1.57508650, 0.10293038],
    [-1.75835059, 2.36253794, 0.35011657, -0.02085782],
])
LAMBDA0_UM = 0.1673


def navarro_index(medium: str, wavelength_nm: float, accommodation_d: float = 0.0) -> float:
    """Refractive index of a Navarro medium at a wavelength (and accommodation, for the lens).

    Parameters
    ----------
    medium : {"cornea", "aqueous", "lens", "vitreous"}
    wavelength_nm : float
    accommodation_d : float, optional
        Adds ``9e-5 (10 A + A^2)`` to the lens (Navarro 1985 Table 4).

    Returns
    -------
    float

    References
    ----------
    Navarro, Santamaria & Bescos, JOSA A 2, 1273 (1985), Eq. 15 and Tables 3-4.
    """
    if medium not in NAVARRO_MEDIA:
        raise VcsimError(f"unknown Navarro medium {medium!r}")
    lam = check_wavelength_nm(wavelength_nm) * 1e-3
    el = 1.0 / (lam * lam - LAMBDA0_UM ** 2)
    a = HERZBERGER @ np.array([1.0, lam * lam, el, el * el])
    n = float(np.dot(a, NAVARRO_MEDIA[medium]))
    if medium == "lens":
        n += 9e-5 * (10.0 * accommodation_d + accommodation_d ** 2)
    return n


def navarro_medium(name: str, accommodation_d: float = 0.0) -> Material:
    """A Navarro medium (its dispersion; the lens at an accommodation) as a :class:`Material`."""
    label = f"navarro-{name}" if accommodation_d == 0 else f"navarro-{name}(A={accommodation_d:.6g})"
    return Material(label, lambda nm, name=name, a=accommodation_d: navarro_index(name, nm, a))


for _name in NAVARRO_MEDIA:
    register_material(navarro_medium(_name))
