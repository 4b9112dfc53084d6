"""Where a campaign runs, checked before anything heavy is imported or written: the Dask
scheduler's address (``--scheduler tcp://HOST:PORT``), that something answers there within
``--connect-timeout`` seconds, and the size of a local cluster (``--workers``).

A plain TCP connection is tried first: a refused connection or an unknown host is then an
error within milliseconds (Dask's own client retries until its timeout, since a scheduler
may be starting), and only a host that does not answer at all takes the whole timeout. On
``tcp://`` a Dask scheduler speaks first (its half of the handshake, as soon as it accepts):
a listener that stays silent for the timeout is not one, and is refused here, because Dask's
client does not time its handshake out and would wait forever. (The scheduler logs the probe
as a connection "closed before handshake completed".) This module imports neither Dask nor
the simulation, so the analysis scripts call it before they do.
"""

from __future__ import annotations

import math
import re
import socket
import time

from drake_exo.config_io import COMMAND_LINE, ConfigError

__all__ = [
    "DEFAULT_CONNECT_TIMEOUT",
    "MAX_CONNECT_TIMEOUT",
    "MAX_WORKERS",
    "add_cluster_arguments",
    "check_connect_timeout",
    "check_scheduler_address",
    "check_workers",
    "probe_scheduler",
]

#: How long a scheduler has to answer [s] (``--connect-timeout``): on a network that
#: reaches it, a Dask scheduler answers in milliseconds.
DEFAULT_CONNECT_TIMEOUT = 5.0
#: Longest ``--connect-timeout`` accepted [s].
MAX_CONNECT_TIMEOUT = 3600.0
#: Most worker processes of a local cluster (``--workers``): each holds a whole drake_exo.
MAX_WORKERS = 256
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.\-]*):([0-9]+)")


def add_cluster_arguments(parser) -> None:
    """The options every campaign script shares: --scheduler, --workers, --connect-timeout."""
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 "
                             "(default: a local cluster)")
    parser.add_argument("--workers", type=int, default=None,
                        help="local cluster size (default: one worker per core)")
    parser.add_argument("--connect-timeout", type=float, default=DEFAULT_CONNECT_TIMEOUT,
                        metavar="SECONDS",
                        help="how long --scheduler has to answer (default "
                             f"{DEFAULT_CONNECT_TIMEOUT:g} s)")


def _split(address: str) -> tuple[str, int]:
    """(host, port) of a valid address."""
    match = _ADDRESS.fullmatch(address)
    assert match is not None
    return match.group(2).strip("[]"), int(match.group(3))


def check_scheduler_address(address: str) -> str:
    """``address`` (stripped) if it is a Dask scheduler address ``tcp://HOST:PORT`` (or
    ``tls://``) with a port in 1-65535; else ConfigError naming ``--scheduler``."""
    text = address.strip()
    match = _ADDRESS.fullmatch(text)
    if not match:
        raise ConfigError(COMMAND_LINE, "--scheduler", f"{address!r} is not a scheduler "
                          "address tcp://HOST:PORT (e.g. tcp://10.0.0.5:8786)")
    port = int(match.group(3))
    if not 1 <= port <= 65535:
        raise ConfigError(COMMAND_LINE, "--scheduler", f"{address!r}: port {port} is not in "
                          "1-65535")
    return text


def check_workers(workers: int | None) -> None:
    """Raises ConfigError naming ``--workers`` unless it is None (one per core) or an
    integer in [1, MAX_WORKERS]."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_WORKERS):
        raise ConfigError(COMMAND_LINE, "--workers", f"needs an integer in [1, {MAX_WORKERS}]"
                          f" (worker processes of the local cluster), got {workers!r}")


def check_connect_timeout(seconds: float) -> None:
    """Raises ConfigError naming ``--connect-timeout`` unless it is in (0, MAX] seconds."""
    if (isinstance(seconds, bool) or not isinstance(seconds, (int, float))
            or not math.isfinite(seconds) or not 0 < seconds <= MAX_CONNECT_TIMEOUT):
        raise ConfigError(COMMAND_LINE, "--connect-timeout", f"needs seconds in (0, "
                          f"{MAX_CONNECT_TIMEOUT:g}], got {seconds!r}")


def unreachable(address: str, timeout: float, reason: str) -> ConfigError:
    """The error for a scheduler that did not answer, naming ``--scheduler``."""
    return ConfigError(COMMAND_LINE, "--scheduler", f"{address}: no Dask scheduler answered "
                       f"within {timeout:g} s ({reason}); start one ('dask scheduler'), "
                       "check the address, or allow longer with --connect-timeout")


def probe_scheduler(address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> float:
    """Opens (and closes) a TCP connection to the scheduler at a valid ``address`` within
    ``timeout`` s and, on ``tcp://``, waits for its first byte (module docstring); returns
    the seconds it took. Raises ConfigError naming ``--scheduler``: connection refused,
    unknown host, no answer in time, or a listener that is not a Dask scheduler."""
    host, port = _split(address)
    start = time.monotonic()
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            if address.startswith("tcp://"):
                sock.settimeout(max(timeout - (time.monotonic() - start), 1e-3))
                try:
                    first = sock.recv(1)
                except TimeoutError:
                    raise unreachable(address, timeout, "something listens there but said "
                                      "nothing: not a Dask scheduler") from None
                if not first:
                    raise unreachable(address, timeout, "something listens there but closed "
                                      "the connection at once: not a Dask scheduler")
    except socket.gaierror as e:
        raise unreachable(address, timeout, f"unknown host {host!r}: {e.strerror or e}"
                          ) from None
    except TimeoutError:
        raise unreachable(address, timeout, "no answer") from None
    except OSError as e:
        raise unreachable(address, timeout, e.strerror or str(e)) from None
    return time.monotonic() - start
