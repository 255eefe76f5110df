"""Certificates and banks: round trip, and every refusal names its problem."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from invariant_sets import (
    CertificateError,
    check_certificate,
    load_certificate,
    read_bank,
    save_certificate,
    write_bank,
)
from invariant_sets.certificate import ARRAY_NAMES, arrays_hash


@pytest.fixture()
def cert_file(tmp_path, head, head_rpi):
    sys, S, C = head
    path = tmp_path / "head.npz"
    meta = save_certificate(
        path, head_rpi.P, sys, S, C, coordinates=["e_x", "v_x", "v_ref"],
        units=["um", "mm/s", "mm/s"], metadata={"axis": "x", "segment": [-0.055, 0.055]},
        algorithm="rpi_inner",
    )
    return path, meta


def _rewrite(path, arrays, metadata):
    out = dict(arrays)
    out["metadata"] = np.array(json.dumps(metadata))
    with open(path, "wb") as fh:
        np.savez(fh, **out)


def test_round_trip(cert_file, head, head_rpi):
    path, meta = cert_file
    sys, S, C = head
    cert = load_certificate(path)
    assert cert.metadata["verification"]["passed"] is True
    assert cert.metadata["coordinates"] == ["e_x", "v_x", "v_ref"]
    assert cert.metadata["caller"] == {"axis": "x", "segment": [-0.055, 0.055]}
    assert cert.metadata["arrays_sha256"] == meta["arrays_sha256"]
    np.testing.assert_array_equal(cert.arrays["A"], head_rpi.P.A)
    np.testing.assert_array_equal(cert.arrays["F"], sys.F)
    # absent mixed constraints are stored as empty arrays with the right shapes
    assert cert.arrays["Y_z"].shape == (0, 3) and cert.arrays["Y_u"].shape == (0, 1)
    assert set(ARRAY_NAMES) <= set(cert.arrays)
    assert cert.system.n == 3
    res = check_certificate(path)
    assert res.passed, res.message


def test_refuses_wrong_schema(cert_file):
    path, _ = cert_file
    cert = load_certificate(path)
    meta = dict(cert.metadata)
    meta["schema_version"] = 99
    _rewrite(path, cert.arrays, meta)
    with pytest.raises(CertificateError, match="schema version 99"):
        load_certificate(path)
    meta["schema"] = "something.else"
    _rewrite(path, cert.arrays, meta)
    with pytest.raises(CertificateError, match="wrong schema"):
        load_certificate(path)


def test_refuses_hash_mismatch(cert_file):
    path, _ = cert_file
    cert = load_certificate(path)
    arrays = dict(cert.arrays)
    b = arrays["b"].copy()
    b[0] += 10.0  # a facet pushed outward: must not be accepted silently
    arrays["b"] = b
    _rewrite(path, arrays, cert.metadata)
    with pytest.raises(CertificateError, match="hash mismatch"):
        load_certificate(path)
    with pytest.raises(CertificateError, match="rebuild"):
        check_certificate(path)


def test_refuses_truncated_and_garbage(cert_file):
    path, _ = cert_file
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CertificateError, match="truncated or corrupted"):
        load_certificate(path)
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(CertificateError, match="truncated or corrupted"):
        load_certificate(path)


def test_refuses_missing_array(cert_file):
    path, _ = cert_file
    cert = load_certificate(path)
    arrays = {k: v for k, v in cert.arrays.items() if k != "W_A"}
    _rewrite(path, arrays, cert.metadata)
    with pytest.raises(CertificateError, match="W_A"):
        load_certificate(path)


def test_hash_is_of_the_arrays(cert_file):
    path, meta = cert_file
    cert = load_certificate(path)
    assert arrays_hash(cert.arrays) == meta["arrays_sha256"]
    with zipfile.ZipFile(path) as zf:
        names = {n.removesuffix(".npy") for n in zf.namelist()}
    assert names == set(ARRAY_NAMES) | {"metadata"}


@pytest.fixture()
def bank_dir(tmp_path, head, head_rpi, head_max):
    sys, S, C = head
    entries = [
        {"name": "x_rpi", "P": head_rpi.P, "system": sys, "S": S, "C": C,
         "metadata": {"axis": "x"}, "algorithm": "rpi_inner"},
        {"name": "x_max", "P": head_max.P, "system": sys, "S": S, "C": C,
         "metadata": {"axis": "x"}, "algorithm": "max_rci"},
    ]
    d = tmp_path / "bank"
    manifest = write_bank(d, entries, bank_metadata={"scenario": "standin"})
    return d, manifest


def test_bank_round_trip(bank_dir):
    d, manifest = bank_dir
    assert manifest["all_verified"] is True
    bank = read_bank(d)
    assert [c.path.name for c in bank.certificates] == ["x_rpi.npz", "x_max.npz"]
    assert bank.manifest["bank_metadata"] == {"scenario": "standin"}
    # no temporary directories are left next to the bank
    assert sorted(p.name for p in d.parent.iterdir()) == ["bank"]
    # rewriting replaces the bank as a whole
    write_bank(d, [{"name": "only", "P": bank.certificates[0].P,
                    "system": bank.certificates[0].system, "S": bank.certificates[0].S,
                    "C": bank.certificates[0].C}])
    assert [c.path.name for c in read_bank(d).certificates] == ["only.npz"]


def test_bank_refuses_extra_file(bank_dir):
    d, _ = bank_dir
    (d / "stray.npz").write_bytes((d / "x_rpi.npz").read_bytes())
    with pytest.raises(CertificateError, match=r"manifest/file mismatch.*stray\.npz"):
        read_bank(d)


def test_bank_refuses_missing_file(bank_dir):
    d, _ = bank_dir
    (d / "x_max.npz").unlink()
    with pytest.raises(CertificateError, match="x_max.npz.*missing"):
        read_bank(d)


def test_bank_refuses_swapped_file(bank_dir):
    d, _ = bank_dir
    # a valid certificate, but not the one the manifest lists under this name
    (d / "x_max.npz").write_bytes((d / "x_rpi.npz").read_bytes())
    with pytest.raises(CertificateError, match="file hash differs"):
        read_bank(d)


def test_bank_refuses_missing_or_bad_manifest(bank_dir):
    d, _ = bank_dir
    (d / "manifest.json").write_text("{ not json")
    with pytest.raises(CertificateError, match="corrupted manifest"):
        read_bank(d)
    (d / "manifest.json").unlink()
    with pytest.raises(CertificateError, match="no manifest.json"):
        read_bank(d)


def test_bank_failed_write_leaves_old_bank(bank_dir, head):
    d, _ = bank_dir
    sys, S, C = head
    with pytest.raises(ValueError, match="P, S"):
        write_bank(d, [{"name": "bad", "P": "not a polytope", "system": sys, "S": S}])
    assert len(read_bank(d).certificates) == 2
    assert sorted(p.name for p in d.parent.iterdir()) == ["bank"]


def test_the_caller_names_the_producer_and_the_rebuild_command(tmp_path, head, head_rpi):
    sys, S, C = head
    d = tmp_path / "bank"
    manifest = write_bank(d, [{"name": "x", "P": head_rpi.P, "system": sys, "S": S, "C": C}],
                          producer="mytool 2.3")
    assert manifest["producer"] == "mytool 2.3"
    cert = read_bank(d).certificates[0]
    assert cert.metadata["producer"] == "mytool 2.3"
    assert cert.metadata["invariant_sets_version"] == manifest["invariant_sets_version"]
    (d / "manifest.json").unlink()
    with pytest.raises(CertificateError, match=r"rebuild the set bank \(mytool rebuild\)"):
        read_bank(d, rebuild_hint="mytool rebuild")
    # without a hint the refusal still says what to do, in neutral words
    with pytest.raises(CertificateError, match="rebuild the set bank instead of using this file"):
        read_bank(d)
