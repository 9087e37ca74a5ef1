"""A throwaway PostgreSQL server for the tests: `initdb` in a temporary folder, a free loopback port, run as an
unprivileged user when the tests run as root (the server refuses to run as root), stopped at the end."""

from __future__ import annotations

import os
import pwd
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

START_TIMEOUT_S = 60.0
PASSWORD_BYTES = 12


def bindir() -> Path:
    """Where initdb and postgres are (`pg_config --bindir`, else Debian's versioned folder)."""
    found = shutil.which("pg_config")
    if found:
        out = subprocess.run([found, "--bindir"], capture_output=True, text=True, check=False).stdout.strip()
        if out and (Path(out) / "initdb").is_file() and (Path(out) / "postgres").is_file():
            return Path(out)
    for candidate in sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True):
        if (candidate / "initdb").is_file():
            return candidate
    raise RuntimeError("PostgreSQL is not installed (no initdb): `make test` installs Debian's postgresql package")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PostgresServer:
    """`start()` runs initdb and the server; `url(db)` names a database on it; `stop()` shuts it down."""

    user = "ltmem"

    def __init__(self) -> None:
        self.password = secrets.token_hex(PASSWORD_BYTES)
        self.root = Path(tempfile.mkdtemp(prefix="ltmem-pg-"))
        self.port = 0
        self.proc: subprocess.Popen[bytes] | None = None
        self._databases = 0

    @staticmethod
    def _server_user() -> str | None:
        """None when the tests do not run as root; else postgres (Debian's package creates it) or nobody."""
        if os.geteuid() != 0:
            return None
        try:
            return pwd.getpwnam("postgres").pw_name
        except KeyError:
            return "nobody"

    def _as_server_user(self) -> list[str]:
        user = self._server_user()
        return [] if user is None else ["runuser", "-u", user, "--"]

    def start(self) -> None:
        bin_ = bindir()
        wrap = self._as_server_user()
        data, sockets = self.root / "data", self.root / "sockets"
        sockets.mkdir()
        pwfile = self.root / "pwfile"
        pwfile.write_text(self.password + "\n")
        user = self._server_user()
        if user is not None:
            entry = pwd.getpwnam(user)
            os.chmod(self.root, 0o700)
            for p in (self.root, sockets, pwfile):
                os.chown(p, entry.pw_uid, entry.pw_gid)
        subprocess.run(
            [
                *wrap,
                str(bin_ / "initdb"),
                "-D",
                str(data),
                "-U",
                self.user,
                "--pwfile",
                str(pwfile),
                "-E",
                "UTF8",
                "--locale=C.UTF-8",
                "--auth-local=scram-sha-256",
                "--auth-host=scram-sha-256",
                "--no-sync",
            ],
            check=True,
            capture_output=True,
        )
        self.port = _free_port()
        # Durability of the test server's own files is not under test (the clients are killed, not the server).
        self.proc = subprocess.Popen(
            [
                *wrap,
                str(bin_ / "postgres"),
                "-D",
                str(data),
                "-p",
                str(self.port),
                "-k",
                str(sockets),
                "-c",
                "listen_addresses=127.0.0.1",
                "-c",
                "fsync=off",
                "-c",
                "full_page_writes=off",
                "-c",
                "max_connections=200",
                "-c",
                "shared_buffers=32MB",
            ],
            stdout=subprocess.DEVNULL,
            stderr=open(self.root / "server.log", "wb"),  # noqa: SIM115
            start_new_session=True,
        )
        self._wait_ready()

    def _wait_ready(self) -> None:
        import psycopg

        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if self.proc is not None and self.proc.poll() is not None:
                raise RuntimeError(f"postgres exited: {(self.root / 'server.log').read_text(errors='replace')}")
            try:
                psycopg.connect(self.url("postgres"), connect_timeout=2).close()
                return
            except psycopg.OperationalError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def url(self, database: str, *, password: str | None = None) -> str:
        return f"postgresql://{self.user}:{password or self.password}@127.0.0.1:{self.port}/{database}"

    def new_database(self, prefix: str = "t") -> str:
        """A fresh, empty database; returns its URL."""
        import psycopg

        self._databases += 1
        name = f"{prefix}{os.getpid()}_{self._databases}"
        with psycopg.connect(self.url("postgres"), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)  # "fast" shutdown: disconnect clients, stop
            try:
                self.proc.wait(START_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        shutil.rmtree(self.root, ignore_errors=True)
