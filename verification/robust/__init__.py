"""The robust verdict of a design over its uncertainty box: the box proof or the
low-rank proof with the sampled worst case (``robust_certificate``), its findings and
its report table.  The common certificate over vertex matrices is
:func:`verification.certify_common`.
"""

from ._robust_cert import robust_certificate as robust_certificate
from ._robust_cert import robust_findings as robust_findings
from ._robust_cert import robust_table as robust_table

__all__ = [
    "robust_certificate",
    "robust_findings",
    "robust_table",
]
