"""Generic polytopes and robust control invariant sets: matrices in, sets out.

Problem class: ``z+ = F z + G u + E_a a + E_w w`` with ``u ∈ U``, a known input ``a`` in a box (seen
by the controller before it chooses ``u``), an unknown disturbance ``w ∈ W``, optional mixed
constraints ``Y``, state constraints ``S`` and a reference domain ``C`` that is not made robust.
Sets are ``C ∩ P`` with ``P = {z : A z <= b}``. The tolerance policy is in
:mod:`invariant_sets.tolerances`.
"""

from .certificate import (
    CertificateError,
    check_certificate,
    load_certificate,
    read_bank,
    save_certificate,
    write_bank,
)
from .mrpi import MRPIResult, mrpi_outer
from .polytope import DeadlineExceeded, Polytope
from .pre import pre_box
from .rci import RCIResult, feedforward_gain, grow_rci, lqr_gain, max_rci, rpi_inner
from .system import LinearSystem
from .verify import VerificationResult, verify_rci

__all__ = [
    "CertificateError",
    "DeadlineExceeded",
    "MRPIResult",
    "LinearSystem",
    "Polytope",
    "RCIResult",
    "VerificationResult",
    "check_certificate",
    "feedforward_gain",
    "grow_rci",
    "load_certificate",
    "lqr_gain",
    "max_rci",
    "mrpi_outer",
    "pre_box",
    "read_bank",
    "rpi_inner",
    "save_certificate",
    "verify_rci",
    "write_bank",
]
