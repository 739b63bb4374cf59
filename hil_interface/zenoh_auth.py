"""The secrets of a run's Zenoh sessions: who may join (docs/zenoh_layout.md,
Trust boundary).

- Credentials: a file of one line ``USER:PASSWORD``, readable by its owner
  only (mode 0600). Every session of a run gives that user and password and
  admits only peers that give them back (Zenoh's ``usrpwd`` authentication:
  the file is Zenoh's ``dictionary_file``). ``v15 run`` makes one per run
  (:func:`create_run_credentials`: a fresh ``secrets`` token in a private
  0700 folder, removed when the run ends); ``v15 credentials FILE`` makes
  one for processes started by hand, a router or several hosts.
- TLS keys (several hosts): a folder holding ``ca.pem`` (the certificate
  authority every side trusts), ``cert.pem`` and ``key.pem`` (the run's
  certificate, signed by it, and its private key, mode 0600), given or made
  by :func:`write_tls_keys` (``v15 credentials FILE --tls DIR``).

A process finds its credentials in the ``V15_ZENOH_CREDENTIALS`` environment
variable (a path: the password is only ever in the file) and its TLS folder
in ``V15_ZENOH_TLS``; the supervisor hands both to the processes it starts.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "credentials"
>>> write_credentials(path).user
'v15'
>>> oct(path.stat().st_mode & 0o777)
'0o600'
>>> import shutil; shutil.rmtree(path.parent)
"""

from __future__ import annotations

import os
import secrets
import shutil
import stat
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from v15base.errors import UserError

__all__ = ["CREDENTIALS_ENV", "TLS_ENV", "TLS_FILES", "Credentials", "TlsKeys",
           "create_run_credentials", "credentials_from_env", "read_credentials", "read_tls",
           "remove_run_credentials", "tls_from_env", "write_credentials", "write_tls_keys"]

CREDENTIALS_ENV = "V15_ZENOH_CREDENTIALS"
TLS_ENV = "V15_ZENOH_TLS"
TLS_FILES = ("ca.pem", "cert.pem", "key.pem")
USER = "v15"
RUN_FOLDER_PREFIX = "v15-run-"


@dataclass(frozen=True)
class Credentials:
    """The user and password of a credentials file (``path``)."""

    path: str
    user: str
    password: str = field(repr=False)     # never in a log or a traceback


@dataclass(frozen=True)
class TlsKeys:
    """The TLS files of one host (see the module text)."""

    ca: str
    cert: str
    key: str


def _owner_only(path: Path, what: str) -> os.stat_result:
    try:
        st = path.stat()
    except OSError as exc:
        raise UserError(f"{what} {path}: {exc.strerror}") from None
    if st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise UserError(f"{what} {path}: must belong to you and be readable by you only "
                        f"(mode {stat.S_IMODE(st.st_mode):04o}; chmod 600 {path})")
    return st


def read_credentials(path) -> Credentials:
    """The credentials of the file at ``path``, or a UserError naming it."""
    path = Path(path)
    st = _owner_only(path, "credentials")
    if not stat.S_ISREG(st.st_mode):
        raise UserError(f"credentials {path}: not a file")
    lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    user, _, password = (lines[0] if len(lines) == 1 else "").partition(":")
    if not user or len(password) < 16 or ":" in password:
        raise UserError(f"credentials {path}: expected one line USER:PASSWORD (a password of "
                        "16 characters or more, without ':'; `v15 credentials FILE` makes one)")
    return Credentials(str(path), user, password)


def write_credentials(path) -> Credentials:
    """A new credentials file at ``path`` (refused if it exists): user ``v15``,
    a random password of 43 characters, mode 0600 from its creation."""
    path = Path(path)
    password = secrets.token_urlsafe(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise UserError(f"credentials {path}: exists already (a new run needs a new file; "
                        "remove it first)") from None
    except OSError as exc:
        raise UserError(f"credentials {path}: {exc.strerror}") from None
    with os.fdopen(fd, "w") as fh:
        fh.write(f"{USER}:{password}\n")
    return Credentials(str(path), USER, password)


def create_run_credentials() -> Credentials:
    """Fresh credentials of one run, in a new private folder (0700) of the
    user's runtime directory (``$XDG_RUNTIME_DIR``, else the temporary one)."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    base = runtime if runtime and os.path.isdir(runtime) else None
    folder = tempfile.mkdtemp(prefix=RUN_FOLDER_PREFIX, dir=base)      # mode 0700
    return write_credentials(Path(folder) / "credentials")


def remove_run_credentials(credentials: Credentials) -> None:
    """Remove what :func:`create_run_credentials` made (the file, its folder)."""
    folder = Path(credentials.path).parent
    if folder.name.startswith(RUN_FOLDER_PREFIX):
        shutil.rmtree(folder, ignore_errors=True)
    else:
        Path(credentials.path).unlink(missing_ok=True)


def credentials_from_env() -> Credentials | None:
    """The credentials named by ``V15_ZENOH_CREDENTIALS``, or None."""
    value = os.environ.get(CREDENTIALS_ENV, "").strip()
    return read_credentials(value) if value else None


def read_tls(folder) -> TlsKeys:
    """The TLS files of ``folder`` (all three there, the key private), or a
    UserError naming the missing one."""
    folder = Path(folder)
    for name in TLS_FILES:
        if not (folder / name).is_file():
            raise UserError(f"TLS folder {folder}: {name} is missing (expected "
                            f"{', '.join(TLS_FILES)}; docs/zenoh_layout.md, Trust boundary)")
    _owner_only(folder / "key.pem", "TLS key")
    return TlsKeys(*(str((folder / name).resolve()) for name in TLS_FILES))


def write_tls_keys(folder, hosts=("localhost",)) -> TlsKeys:
    """New TLS keys in ``folder`` (made 0700; refused if it holds keys
    already), made with the ``openssl`` command: a certificate authority
    (``ca.pem``; its private key is deleted once it has signed, so nobody can
    sign another) and one certificate for ``hosts`` (names or IP addresses)
    with its key. Copy the folder to every host of the run."""
    folder = Path(folder)
    if shutil.which("openssl") is None:
        raise UserError("TLS keys: the openssl command is not installed (or give a folder of "
                        f"{', '.join(TLS_FILES)} made elsewhere)")
    if any((folder / name).exists() for name in TLS_FILES):
        raise UserError(f"TLS folder {folder}: holds keys already (remove them first)")
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    san = ",".join(("IP:" if h.replace(".", "").isdigit() or ":" in h else "DNS:") + h
                   for h in hosts)
    curve = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes"]
    steps = [["req", "-x509", *curve, "-keyout", "ca.key", "-out", "ca.pem", "-days", "365",
              "-subj", "/CN=v15 run authority"],
             ["req", *curve, "-keyout", "key.pem", "-out", "host.csr", "-subj",
              f"/CN={hosts[0]}"],
             ["x509", "-req", "-in", "host.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
              "-CAcreateserial", "-out", "cert.pem", "-days", "365", "-extfile", "san.ext"]]
    old_umask = os.umask(0o077)                # the keys are private from their creation
    try:
        (folder / "san.ext").write_text(f"subjectAltName={san}\n")
        for args in steps:
            done = subprocess.run(["openssl", *args], cwd=folder, capture_output=True, text=True)
            if done.returncode != 0:
                raise UserError(f"TLS keys in {folder}: openssl {args[0]} failed: "
                                f"{done.stderr.strip().splitlines()[-1:]}")
    finally:
        os.umask(old_umask)
        for name in ("ca.key", "host.csr", "san.ext", "ca.srl"):
            (folder / name).unlink(missing_ok=True)
    return read_tls(folder)


def tls_from_env() -> TlsKeys | None:
    """The TLS files of the folder named by ``V15_ZENOH_TLS``, or None."""
    value = os.environ.get(TLS_ENV, "").strip()
    return read_tls(value) if value else None
