"""Self-contained set certificates (``.npz``) and banks of them (directory + ``manifest.json``).

A certificate holds every array needed to re-check the set without this toolbox (see
``docs/invariant_sets.md``): ``A, b`` (facets of P), ``C_A, C_b`` (reference domain), ``F, G, E_w,
W_A, W_b, E_a, a_max, U_A, U_b``, ``Y_z, Y_u, Y_a, Y_b`` (empty with the right shapes when absent),
``S_A, S_b`` (state constraints), and ``metadata``: a JSON string (0-d unicode array) with the
schema
version, coordinate names and units, the caller's fields, the algorithm, the verification result,
the producer (a name and version the caller passes, e.g. its own package), the version of this
package, and ``arrays_sha256``: the SHA-256 of the arrays in a canonical encoding (see
:func:`arrays_hash`). Files are written atomically; a bank is written into a temporary directory
next to the target and renamed into place, so a half-written bank never looks valid.

Every refusal (:class:`CertificateError`) ends with a rebuild hint; the caller may pass the command
that rebuilds its bank (``rebuild_hint``) so that the message tells its users what to run.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .polytope import Polytope
from .system import LinearSystem
from .verify import VerificationResult, verify_rci
from .verify_witness import verify_rci_witness

__all__ = [
    "ARRAY_NAMES",
    "BANK_SCHEMA",
    "BANK_SCHEMA_VERSION",
    "MANIFEST",
    "SCHEMA",
    "SCHEMA_VERSION",
    "Bank",
    "Certificate",
    "CertificateError",
    "arrays_hash",
    "certificate_arrays",
    "check_certificate",
    "load_certificate",
    "read_bank",
    "save_certificate",
    "write_bank",
]

#: A path argument.
PathArg = str | os.PathLike[str]

SCHEMA = "invariant_sets.certificate"
SCHEMA_VERSION = 1
BANK_SCHEMA = "invariant_sets.bank"
BANK_SCHEMA_VERSION = 1
MANIFEST = "manifest.json"

#: Arrays every certificate carries, in the canonical hashing order.
ARRAY_NAMES = (
    "A", "b", "C_A", "C_b", "F", "G", "E_w", "W_A", "W_b", "E_a", "a_max", "U_A", "U_b",
    "Y_z", "Y_u", "Y_a", "Y_b", "S_A", "S_b",
)
#: Arrays a certificate carries when its set comes with a linear witness ``u = K_z z + K_a a``
#: (hashed after the others, in this order).
WITNESS_NAMES = ("K_z", "K_a")



class CertificateError(ValueError):
    """A certificate or bank that must not be used (wrong schema, hash, truncated, mismatch)."""


def _rebuild(hint: str | None) -> str:
    """The end of every refusal message: what to do instead of using the file."""
    how = f" ({hint})" if hint else ""
    return f"rebuild the set bank{how} instead of using this file"


def _producer(producer: str | None) -> str:
    """Who wrote the file: the caller's name and version, else this package."""
    return producer or f"invariant_sets {__version__}"


def _names(arrays: dict[str, Any]) -> tuple[str, ...]:
    """The array names of a certificate in hashing order (with the witness when it has one)."""
    return ARRAY_NAMES + (WITNESS_NAMES if all(k in arrays for k in WITNESS_NAMES) else ())


def arrays_hash(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over ``name, shape, float64 little-endian bytes`` of :data:`ARRAY_NAMES` in order
    (then :data:`WITNESS_NAMES` when the certificate carries a witness)."""
    h = hashlib.sha256()
    for name in _names(arrays):
        arr = np.ascontiguousarray(np.asarray(arrays[name], dtype="<f8"))
        h.update(name.encode())
        h.update(json.dumps(list(arr.shape)).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else str(v)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def certificate_arrays(
    P: Polytope, system: LinearSystem, S: Polytope, C: Polytope | None = None
) -> dict[str, np.ndarray]:
    """The arrays of a certificate for the set ``C ∩ P`` of one model."""
    n = system.n
    C = Polytope.full_space(n) if C is None else C
    return {
        "A": np.array(P.A), "b": np.array(P.b), "C_A": np.array(C.A).reshape(-1, n),
        "C_b": np.array(C.b), "F": np.array(system.F), "G": np.array(system.G),
        "E_w": np.array(system.E_w), "W_A": np.array(system.W_A), "W_b": np.array(system.W_b),
        "E_a": np.array(system.E_a), "a_max": np.array(system.a_max),
        "U_A": np.array(system.U_A), "U_b": np.array(system.U_b),
        "Y_z": np.array(system.Y_z), "Y_u": np.array(system.Y_u), "Y_a": np.array(system.Y_a),
        "Y_b": np.array(system.Y_b), "S_A": np.array(S.A), "S_b": np.array(S.b),
    }


def _atomic_write_npz(path: Path, arrays: dict[str, Any]) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_certificate(
    path: PathArg,
    P: Polytope,
    system: LinearSystem,
    S: Polytope,
    C: Polytope | None = None,
    *,
    coordinates: list[str] | None = None,
    units: list[str] | None = None,
    metadata: dict[str, Any] | None = None,
    algorithm: str | None = None,
    verification: VerificationResult | dict[str, Any] | None = None,
    producer: str | None = None,
    witness: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Write one certificate file atomically and return its metadata.

    Parameters
    ----------
    path : path-like
        Target ``.npz`` file.
    P, C, S : Polytope
        The set ``C ∩ P`` and the state constraints it certifies (caller's scaled units).
    system : LinearSystem
        The model this file certifies (a set shared by several models is written once per model).
    coordinates, units : list of str, optional
        Names and units of the state coordinates (e.g. ``["e_x", "v_x", "v_ref"]``,
        ``["um", "mm/s", "mm/s"]``).
    metadata : dict, optional
        Caller fields passed through (axis, segment interval, scenario hash, tolerances ...).
    algorithm : str, optional
        How the set was built.
    verification : VerificationResult or dict, optional
        Result of :func:`verify_rci` for this model; when omitted the verifier is run here.
    producer : str, optional
        Name and version of the program that computed the set (e.g. ``"mytool 1.2"``), stored as
        ``producer``; default ``"invariant_sets <version>"``.
    witness : (K_z, K_a), optional
        The linear feedback ``u = K_z z + K_a a`` that holds the set for this model, stored (and
        hashed) so that :func:`check_certificate` can repeat the facet-by-facet check.
    """
    path = Path(path)
    if not isinstance(P, Polytope) or not isinstance(S, Polytope):
        raise ValueError("P, S: got non-Polytope values; allowed: Polytope objects")
    if not isinstance(system, LinearSystem):
        raise ValueError(f"system: got {type(system).__name__}; allowed: a LinearSystem")
    n = system.n
    for name, lst in (("coordinates", coordinates), ("units", units)):
        if lst is not None and len(lst) != n:
            raise ValueError(f"{name}: got {len(lst)} entries; allowed: one per state ({n})")
    arrays = certificate_arrays(P, system, S, C)
    if witness is not None:
        K_z = np.asarray(witness[0], float)
        K_a = np.asarray(witness[1], float)
        m, p = system.G.shape[1], system.E_a.shape[1]
        if K_z.shape != (m, n) or K_a.reshape(m, -1).shape[1] != p:
            raise ValueError(f"witness: got shapes {K_z.shape}, {K_a.shape}; allowed: ({m}, {n}), "
                             f"({m}, {p})")
        arrays["K_z"], arrays["K_a"] = K_z, K_a.reshape(m, p)
    if verification is None:
        verification = verify_rci(
            arrays["A"], arrays["b"], system, C_A=arrays["C_A"], C_b=arrays["C_b"],
            S_A=arrays["S_A"], S_b=arrays["S_b"],
        )
    ver = verification.to_dict() if isinstance(verification, VerificationResult) else verification
    meta = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "coordinates": list(coordinates) if coordinates else [f"z{i}" for i in range(n)],
        "units": list(units) if units else ["" for _ in range(n)],
        "caller": _jsonable(metadata or {}),
        "algorithm": algorithm or "unspecified",
        "verification": _jsonable(ver),
        "producer": _producer(producer),
        "invariant_sets_version": __version__,
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "arrays_sha256": arrays_hash(arrays),
    }
    out: dict[str, Any] = dict(arrays)
    out["metadata"] = np.array(json.dumps(meta, sort_keys=True))
    _atomic_write_npz(path, out)
    return meta


@dataclass(frozen=True)
class Certificate:
    """A loaded, hash-checked certificate."""

    path: Path
    arrays: dict[str, np.ndarray]
    metadata: dict[str, Any]

    @property
    def P(self) -> Polytope:
        """Robust part ``{A z <= b}``."""
        return Polytope(self.arrays["A"], self.arrays["b"])

    @property
    def C(self) -> Polytope:
        """Reference domain."""
        return Polytope(self.arrays["C_A"], self.arrays["C_b"], n=self.arrays["F"].shape[0])

    @property
    def S(self) -> Polytope:
        """State constraints."""
        return Polytope(self.arrays["S_A"], self.arrays["S_b"], n=self.arrays["F"].shape[0])

    @property
    def witness(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored linear witness ``(K_z, K_a)``, or ``None``."""
        if "K_z" not in self.arrays:
            return None
        return self.arrays["K_z"], self.arrays["K_a"]

    @property
    def system(self) -> LinearSystem:
        """The model as a :class:`LinearSystem`."""
        a = self.arrays
        has_y = a["Y_b"].size > 0
        return LinearSystem(
            a["F"], a["G"], a["E_a"], a["a_max"], a["E_w"], a["W_A"], a["W_b"], a["U_A"],
            a["U_b"], *((a["Y_z"], a["Y_u"], a["Y_a"], a["Y_b"]) if has_y else ()),
        )


def load_certificate(path: PathArg, rebuild_hint: str | None = None) -> Certificate:
    """Load a certificate, refusing it (``CertificateError``) unless schema and hash match.

    ``rebuild_hint`` (e.g. the caller's rebuild command) is shown in every refusal.
    """
    path = Path(path)
    rebuild = _rebuild(rebuild_hint)
    if not path.is_file():
        raise CertificateError(f"{path}: certificate file not found; {rebuild}")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {k: np.array(data[k]) for k in data.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise CertificateError(
            f"{path}: truncated or corrupted certificate ({type(exc).__name__}: {exc}); {rebuild}"
        ) from exc
    missing = [k for k in (*ARRAY_NAMES, "metadata") if k not in contents]
    if missing:
        raise CertificateError(f"{path}: certificate lacks arrays {missing}; {rebuild}")
    try:
        meta = json.loads(str(contents["metadata"]))
    except json.JSONDecodeError as exc:
        raise CertificateError(f"{path}: metadata is not valid JSON ({exc}); {rebuild}") from exc
    if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
        raise CertificateError(
            f"{path}: wrong schema {meta.get('schema') if isinstance(meta, dict) else meta!r}, "
            f"expected {SCHEMA!r}; {rebuild}"
        )
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise CertificateError(
            f"{path}: schema version {meta.get('schema_version')!r} is not the supported "
            f"{SCHEMA_VERSION}; {rebuild}"
        )
    arrays = {k: contents[k] for k in _names(contents)}
    digest = arrays_hash(arrays)
    if digest != meta.get("arrays_sha256"):
        raise CertificateError(
            f"{path}: hash mismatch (arrays hash {digest[:12]}…, recorded "
            f"{str(meta.get('arrays_sha256'))[:12]}…): the arrays were modified; {rebuild}"
        )
    return Certificate(path=path, arrays=arrays, metadata=meta)


def check_certificate(path: PathArg, rebuild_hint: str | None = None) -> VerificationResult:
    """Re-run the independent verifier on a certificate file alone (refusals as
    :func:`load_certificate`)."""
    cert = load_certificate(path, rebuild_hint)
    a = cert.arrays
    model = {k: a[k] for k in ARRAY_NAMES}
    if cert.witness is not None:
        # the facet check of the stored witness first; the vertex check decides if it fails
        res = verify_rci_witness(a["A"], a["b"], model, cert.witness, C_A=a["C_A"], C_b=a["C_b"],
                                 S_A=a["S_A"], S_b=a["S_b"])
        if res.passed:
            return res
    return verify_rci(
        a["A"], a["b"], model, C_A=a["C_A"], C_b=a["C_b"], S_A=a["S_A"], S_b=a["S_b"],
    )


# ---------------------------------------------------------------------- banks
@dataclass(frozen=True)
class Bank:
    """A loaded bank: its manifest and the certificates in manifest order."""

    path: Path
    manifest: dict[str, Any]
    certificates: tuple[Certificate, ...]


def write_bank(
    directory: PathArg,
    entries: list[dict[str, Any]],
    bank_metadata: dict[str, Any] | None = None,
    overwrite: bool = True,
    producer: str | None = None,
) -> dict[str, Any]:
    """Write a whole bank atomically: every file into a temp dir next to ``directory``, then rename.

    Parameters
    ----------
    directory : path-like
        Target bank directory (replaced as a whole when it exists and ``overwrite``).
    entries : list of dict
        One per set file: ``name`` (file stem, ``[A-Za-z0-9_.-]``) and the arguments of
        :func:`save_certificate` (``P, system, S``, optional ``C, coordinates, units, metadata,
        algorithm, verification``).
    bank_metadata : dict, optional
        Caller fields for the manifest (scenario, machine, adjacency pairs checked ...).
    overwrite : bool
        Replace an existing bank (else ``ValueError``).
    producer : str, optional
        Name and version of the caller, stored in the manifest and in every file (see
        :func:`save_certificate`).

    Returns
    -------
    dict
        The manifest written.
    """
    target = Path(directory).absolute()
    if target.exists() and not overwrite:
        raise ValueError(f"directory: got existing {target}; allowed: a new path or overwrite")
    if not entries:
        raise ValueError("entries: got an empty list; allowed: at least one set")
    names = [e.get("name") for e in entries]
    for nm in names:
        if not isinstance(nm, str) or not nm or any(
            not (c.isalnum() or c in "_.-") for c in nm
        ):
            raise ValueError(f"entries[].name: got {nm!r}; allowed: letters, digits, '_.-'")
    if len(set(names)) != len(names):
        raise ValueError(f"entries[].name: got duplicates in {names}; allowed: unique names")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        sets = []
        for e in entries:
            kw = {k: v for k, v in e.items() if k != "name"}
            fname = f"{e['name']}.npz"
            meta = save_certificate(tmp / fname, producer=producer, **kw)
            sets.append({
                "file": fname,
                "sha256": _file_hash(tmp / fname),
                "arrays_sha256": meta["arrays_sha256"],
                "metadata": meta["caller"],
                "algorithm": meta["algorithm"],
                "verification": meta["verification"],
            })
        manifest = {
            "schema": BANK_SCHEMA,
            "schema_version": BANK_SCHEMA_VERSION,
            "producer": _producer(producer),
            "invariant_sets_version": __version__,
            "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "bank_metadata": _jsonable(bank_metadata or {}),
            "all_verified": all(bool(s["verification"].get("passed")) for s in sets),
            "sets": sets,
        }
        with open(tmp / MANIFEST, "w", encoding="utf-8") as fh:
            json.dump(manifest, fh, indent=2, sort_keys=True)
            fh.flush()
            os.fsync(fh.fileno())
        _fsync_dir(tmp)
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old",
                                        dir=target.parent))
            old.rmdir()
            os.replace(target, old)
        os.replace(tmp, target)
        _fsync_dir(target.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def read_bank(directory: PathArg, rebuild_hint: str | None = None) -> Bank:
    """Load and check a bank; ``CertificateError`` on any mismatch with its manifest.

    ``rebuild_hint`` (e.g. the caller's rebuild command) is shown in every refusal.
    """
    d = Path(directory)
    rebuild = _rebuild(rebuild_hint)
    mpath = d / MANIFEST
    if not mpath.is_file():
        raise CertificateError(f"{d}: no {MANIFEST} (incomplete or not a bank); {rebuild}")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CertificateError(f"{mpath}: corrupted manifest ({exc}); {rebuild}") from exc
    if not isinstance(manifest, dict) or manifest.get("schema") != BANK_SCHEMA:
        raise CertificateError(f"{mpath}: wrong bank schema; expected {BANK_SCHEMA!r}; {rebuild}")
    if manifest.get("schema_version") != BANK_SCHEMA_VERSION:
        raise CertificateError(
            f"{mpath}: bank schema version {manifest.get('schema_version')!r} is not the "
            f"supported {BANK_SCHEMA_VERSION}; {rebuild}"
        )
    sets = manifest.get("sets")
    if not isinstance(sets, list) or not sets:
        raise CertificateError(f"{mpath}: manifest lists no sets; {rebuild}")
    listed = {s.get("file") for s in sets}
    present = {p.name for p in d.glob("*.npz")}
    if present - listed:
        raise CertificateError(
            f"{d}: manifest/file mismatch: files not in the manifest {sorted(present - listed)}; "
            f"{rebuild}"
        )
    certs = []
    for s in sets:
        f = d / str(s.get("file"))
        if not f.is_file():
            raise CertificateError(
                f"{d}: manifest/file mismatch: listed file {s.get('file')!r} is missing; {rebuild}"
            )
        if _file_hash(f) != s.get("sha256"):
            raise CertificateError(
                f"{f}: manifest/file mismatch: file hash differs from the manifest; {rebuild}"
            )
        cert = load_certificate(f, rebuild_hint)
        if cert.metadata["arrays_sha256"] != s.get("arrays_sha256"):
            raise CertificateError(
                f"{f}: manifest/file mismatch: arrays hash differs from the manifest; {rebuild}"
            )
        certs.append(cert)
    return Bank(path=d, manifest=manifest, certificates=tuple(certs))
