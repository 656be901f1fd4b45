"""The eigen test of a commensurate loop: the exact Matignon test (``eigen_test``,
``analyse``), the diagonal balancing that precedes it, the eigenvalue radii, and the
verified eigenvalue enclosures (arb discs, Gershgorin, characteristic-polynomial roots).

Below every other room of :mod:`verification` except the certificate record.
"""

from ._balance import Balanced as Balanced
from ._balance import balance as balance
from ._balance import balance_common as balance_common
from ._eigen import EigenReport as EigenReport
from ._eigen import analyse as analyse
from ._eigen import eigen_test as eigen_test
from ._eigen import sector_distance as sector_distance
from ._radii import Spectrum as Spectrum
from ._radii import spectrum as spectrum
from ._verified import Verified as Verified
from ._verified import verify as verify

__all__ = [
    "analyse",
    "balance",
    "balance_common",
    "Balanced",
    "eigen_test",
    "EigenReport",
    "sector_distance",
    "Spectrum",
    "spectrum",
    "Verified",
    "verify",
]
