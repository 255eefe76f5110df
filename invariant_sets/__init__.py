"""Generic polytopes and robust control invariant sets: matrices in, sets out.

Problem class: ``z+ = F z + G u + E_a a + E_w w`` with ``u ∈ U``, a known input ``a`` in a box (seen
by the controller before it chooses ``u``), an unknown disturbance ``w ∈ W``, optional mixed
constraints ``Y``, state constraints ``S`` and a reference domain ``C`` that is not made robust.
Sets are ``C ∩ P`` with ``P = {z : A z <= b}``. The tolerance policy is in
:mod:`invariant_sets.tolerances`.

The package stands alone (numpy, scipy, highspy, pycddlib): it knows nothing of its callers. What
a caller wants in its files and messages (its name and version as the producer of a certificate,
the command that rebuilds its bank) it passes in.

Modules: :mod:`~invariant_sets.polytope` (the :class:`Polytope` API), :mod:`~invariant_sets.hrep`
(the array-level algorithms behind it: redundancy removal, Fourier–Motzkin, checked vertex
enumeration), :mod:`~invariant_sets.system` (the problem class), :mod:`~invariant_sets.pre` (the
predecessor operator), :mod:`~invariant_sets.rci` (the three algorithms),
:mod:`~invariant_sets.switched` (one set per mode of a switched system, hand-over safe),
:mod:`~invariant_sets.gains` (LQR and feedforward gains for the inner set),
:mod:`~invariant_sets.mrpi` (outer approximation of the minimal RPI set),
:mod:`~invariant_sets.verify` (the independent verifier, which shares no code with the
algorithms), :mod:`~invariant_sets.verify_witness` (the facet-by-facet check of a set that comes
with its linear feedback), :mod:`~invariant_sets.viability` (a proof that *no* RCI set exists:
a constant or switching disturbance no trajectory holds), :mod:`~invariant_sets.certificate`
(files and banks).
"""

from ._version import __version__
from .certificate import (
    Bank,
    Certificate,
    CertificateError,
    check_certificate,
    load_certificate,
    read_bank,
    save_certificate,
    write_bank,
)
from .gains import feedforward_gain, lqr_gain
from .mrpi import MRPIResult, mrpi_outer
from .polytope import DeadlineExceeded, Polytope
from .pre import pre_box
from .rci import RCIResult, grow_rci, max_rci, rpi_inner
from .switched import SwitchedResult, chain_successors, rpi_switched
from .system import LinearSystem
from .verify import VerificationResult, verify_rci
from .verify_witness import verify_handover_witness, verify_rci_witness
from .viability import HoldingResult, holding_test, switching_test, verify_not_held

__all__ = [
    "__version__",
    "Bank",
    "Certificate",
    "CertificateError",
    "DeadlineExceeded",
    "HoldingResult",
    "MRPIResult",
    "LinearSystem",
    "Polytope",
    "RCIResult",
    "SwitchedResult",
    "VerificationResult",
    "chain_successors",
    "check_certificate",
    "feedforward_gain",
    "grow_rci",
    "holding_test",
    "load_certificate",
    "lqr_gain",
    "max_rci",
    "mrpi_outer",
    "pre_box",
    "read_bank",
    "rpi_inner",
    "rpi_switched",
    "save_certificate",
    "switching_test",
    "verify_handover_witness",
    "verify_not_held",
    "verify_rci",
    "verify_rci_witness",
    "write_bank",
]
