"""A self-signed CA and a ``*.spot.robot`` server certificate, as the Spot SDK expects."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path

__all__ = ["SERVER_NAMES", "CertificatePaths", "ensure_certificates"]

SERVER_NAMES = ("*.spot.robot", "spot.robot")
"""DNS names of the server certificate: the SDK always connects to ``<service>.spot.robot``."""


@dataclass(frozen=True)
class CertificatePaths:
    """Where the PEM files are."""

    ca: Path
    cert: Path
    key: Path


def ensure_certificates(directory: str | Path, *, days: int = 3650) -> CertificatePaths:
    """Write (or keep) ``ca.pem``, ``server.pem`` and ``server.key`` in ``directory``.

    Existing files are kept so clients that trust the CA keep trusting a restarted server.

    Raises
    ------
    MissingExtraError
        If ``cryptography`` (part of the ``spot`` extra) is missing.
    """
    d = Path(directory)
    paths = CertificatePaths(d / "ca.pem", d / "server.pem", d / "server.key")
    if paths.ca.is_file() and paths.cert.is_file() and paths.key.is_file():
        return paths
    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    except ImportError as exc:
        from ._errors import missing_extra

        raise missing_extra(exc) from exc
    d.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "lsg-db simulated Spot CA")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name).issuer_name(ca_name)
        .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now).not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                     content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False,
                                     encipher_only=False, decipher_only=False), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "*.spot.robot")]))
        .issuer_name(ca_name)
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now).not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.SubjectAlternativeName([x509.DNSName(n) for n in SERVER_NAMES]),
                       critical=False)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    paths.key.write_bytes(key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption()))
    paths.key.chmod(0o600)
    paths.cert.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    paths.ca.write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    return paths
