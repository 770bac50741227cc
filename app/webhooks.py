"""Webhooks: which callback URLs the server may call, how a body is signed, and the call itself.

A job may carry ``job.webhook`` (``app.spec.Webhook``: a URL and the events to report). Because
the URL comes from a client, the server could be made to call anything it can reach (its own
admin ports, a cloud metadata service, the private network): server-side request forgery. So:

* the host must be on the allow-list ``TUBES_WEBHOOK_ALLOWED_HOSTS`` (exact names or addresses,
  or ``*.example.org`` for its subdomains); with an empty list no webhook is accepted;
* the host is resolved, and every address must be public (``ipaddress``'s ``is_global``, not
  multicast), unless it lies in ``TUBES_WEBHOOK_ALLOWED_NETWORKS`` (e.g. ``127.0.0.1/32`` for a
  receiver on the same machine);
* both checks run when the job is submitted (a 422 at ``spec.job.webhook.url``) and again before
  every delivery, which then connects to the address it has just checked (so a name re-pointed
  between the check and the connection, DNS rebinding, gains nothing);
* redirects are never followed (a 3xx is a failed delivery), and proxies from the environment are
  not used (a proxy would resolve the name itself).

Signature: ``X-Tubes-Signature: sha256=<hex>`` is HMAC-SHA256, keyed with the team's secret
(``TUBES_WEBHOOK_SECRETS``), of ``<X-Tubes-Timestamp>.<raw body>``: the Unix time in seconds, a
full stop, and the body bytes exactly as received. A receiver recomputes it, compares in constant
time, and refuses a timestamp more than a few minutes old (a replay). See :func:`verify`.
Deliveries are queued in the job store when the job changes state and sent by the workers
(``worker.webhooks``), with exponential back-off between attempts.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import socket
import time
from collections.abc import Sequence
from urllib.parse import urlsplit

from app.config import Settings
from app.spec import CaseError, Problem, Webhook

SIGNATURE_HEADER = "X-Tubes-Signature"
TIMESTAMP_HEADER = "X-Tubes-Timestamp"
EVENT_HEADER = "X-Tubes-Event"
DELIVERY_HEADER = "X-Tubes-Delivery"
URL_LOC = ("job", "webhook", "url")

IPAddress = ipaddress.IPv4Address | ipaddress.IPv6Address


class WebhookRefusedError(ValueError):
    """A callback URL this server will not call (the message says why, without any secret)."""


def sign(secret: str, timestamp: int, body: bytes) -> str:
    """``sha256=<hex>``: HMAC-SHA256 keyed with ``secret`` of ``b"<timestamp>." + body``."""
    mac = hmac.new(secret.encode(), f"{int(timestamp)}.".encode() + body, hashlib.sha256)
    return f"sha256={mac.hexdigest()}"


def verify(secret: str, timestamp: str, body: bytes, signature: str, *, tolerance_s: float = 300.0) -> bool:
    """What a receiver does: recompute the signature, compare in constant time, refuse stale timestamps."""
    try:
        sent_at = int(timestamp)
    except ValueError:
        return False
    if abs(time.time() - sent_at) > tolerance_s:
        return False
    return hmac.compare_digest(sign(secret, sent_at, body), signature)


def host_allowed(host: str, allowed: Sequence[str]) -> bool:
    """Whether ``host`` matches an allow-list entry (case-insensitive; ``*.x`` matches subdomains of x)."""
    host = host.lower().rstrip(".")
    for entry in allowed:
        entry = entry.strip().lower().rstrip(".")
        if entry.startswith("*."):
            if host.endswith(entry[1:]) and host != entry[2:]:
                return True
        elif host == entry.strip("[]"):
            return True
    return False


def _address_allowed(address: IPAddress, networks: Sequence[str]) -> bool:
    mapped = getattr(address, "ipv4_mapped", None)
    address = mapped or address
    if any(address in ipaddress.ip_network(n, strict=False) for n in networks):
        return True
    return address.is_global and not address.is_multicast


def check_url(url: str, settings: Settings) -> tuple[str, int, list[str]]:
    """Check a callback URL against the server's policy; returns (host, port, addresses to call).

    Raises
    ------
    WebhookRefusedError
        Not http(s), credentials in the URL, a host not on the allow-list, a name that does not
        resolve, or an address that is not public and not in an allowed network.
    """
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme not in ("http", "https"):
        raise WebhookRefusedError("the URL must be http:// or https://")
    if parts.username is not None or parts.password is not None:
        raise WebhookRefusedError("the URL must not carry credentials (user:password@)")
    host = parts.hostname
    if not host:
        raise WebhookRefusedError("the URL has no host")
    try:
        port = parts.port or (443 if scheme == "https" else 80)
    except ValueError:
        raise WebhookRefusedError("the URL's port is not a number from 0 to 65535") from None
    if not settings.webhook_allowed_hosts:
        raise WebhookRefusedError("this server accepts no webhooks (TUBES_WEBHOOK_ALLOWED_HOSTS is empty)")
    if not host_allowed(host, settings.webhook_allowed_hosts):
        raise WebhookRefusedError(f"host {host!r} is not on this server's allow-list (TUBES_WEBHOOK_ALLOWED_HOSTS)")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError):
        raise WebhookRefusedError(f"host {host!r} does not resolve") from None
    addresses = list(dict.fromkeys(str(info[4][0]) for info in infos))
    for text in addresses:
        if not _address_allowed(ipaddress.ip_address(text.split("%", 1)[0]), settings.webhook_allowed_networks):
            raise WebhookRefusedError(
                f"host {host!r} resolves to {text}, which is not a public address "
                "(allow its network with TUBES_WEBHOOK_ALLOWED_NETWORKS)"
            )
    return host, port, addresses


def check_webhook(webhook: Webhook | None, team: str, settings: Settings) -> None:
    """At submission: the job's webhook is one this server will call for ``team``.

    Raises
    ------
    CaseError
        At ``job.webhook.url`` (the API answers 422 at ``body.spec.job.webhook.url``).
    """
    if webhook is None:
        return
    try:
        check_url(webhook.url, settings)
    except WebhookRefusedError as exc:
        raise CaseError.of([Problem(URL_LOC, str(exc), "webhook_refused")]) from None
    if settings.webhook_secret(team) is None:
        message = f"team {team!r} has no webhook secret on this server (TUBES_WEBHOOK_SECRETS): nothing to sign with"
        raise CaseError.of([Problem(URL_LOC, message, "webhook_refused")])


def post(url: str, body: bytes, headers: dict[str, str], settings: Settings) -> int:
    """POST ``body`` to ``url`` after checking it again; returns the HTTP status (redirects not followed).

    The connection goes to the address just checked, with the URL's host in ``Host`` and (https)
    as the TLS server name, so the certificate is still checked against the name.

    Raises
    ------
    WebhookRefusedError
        The URL is no longer one this server calls.
    httpx.HTTPError
        The receiver could not be reached or did not answer in ``TUBES_WEBHOOK_TIMEOUT_S``.
    """
    import httpx

    host, port, addresses = check_url(url, settings)
    target = httpx.URL(url)
    pinned = target.copy_with(host=addresses[0])
    default_port = 443 if target.scheme == "https" else 80
    host_header = host if port == default_port else f"{host}:{port}"
    if ":" in host and port == default_port:
        host_header = f"[{host}]"
    elif ":" in host:
        host_header = f"[{host}]:{port}"
    extensions = {"sni_hostname": host} if target.scheme == "https" else {}
    with httpx.Client(follow_redirects=False, timeout=settings.webhook_timeout_s, trust_env=False) as client:
        res = client.post(pinned, content=body, headers={**headers, "Host": host_header}, extensions=extensions)
    return res.status_code
