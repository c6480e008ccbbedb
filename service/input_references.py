"""Execute-request inputs given by reference (``{"href": URL}``): off unless a setting turns them on,
then fetched once, from an allow-listed host at a checked address, as JSON, bounded in time and size.

OGC API - Processes 1.0 /req/core/process-execute-inputs: a server supports input values given
in-line and by reference; /req/core/process-execute-input-validation: a referenced value is
resolved, then validated as if it had been given in-line. The route replaces each reference by
the value it names before the inputs are validated (:func:`service.inputs.unwrap`).

A reference is fetched by the API process on behalf of whoever may submit jobs, from inside the
network the service runs in, so every step below keeps it from reaching what the submitter could
not reach themselves (server-side request forgery):

* **off by default** (``RAYDUFF_INPUT_REFERENCES=on`` turns them on);
* the URL's host must be one of ``RAYDUFF_REFERENCE_HOSTS``, matched exactly;
* the name is resolved **once**, and *every* address it resolves to is checked: loopback,
  private, link-local (the cloud metadata address 169.254.169.254 among them), multicast,
  reserved, unspecified and other non-global addresses are refused unless an address or network
  of ``RAYDUFF_REFERENCE_NETWORKS`` holds them;
* the connection is made **to the checked address** (the URL's host replaced by it; the ``Host``
  header and, for https, the TLS server name and certificate check keep the name), so a second
  resolution (DNS rebinding) cannot send the request elsewhere;
* redirects are not followed; proxies of the environment are not used (a proxy would resolve the
  name itself);
* one **total** deadline (``RAYDUFF_REFERENCE_TIMEOUT``) over resolving, connecting and reading
  together, so a server that drips a byte at a time cannot hold a thread for long;
* at most ``max_bytes`` are read (the service's request-size limit: a reference cannot smuggle in
  a larger request than a body could), streaming, and a larger ``Content-Length`` is refused
  before reading;
* the response must be ``200`` with a JSON content type and JSON content.

DESIGN CHOICE: every refusal of a reference that is on is the same 422 problem (:data:`REFUSED`),
whatever went wrong: naming the cause (refused, timed out, which status, how large) would make the
service a port scanner of its own network. The operator finds the cause in the server log (one
``info`` line, without the response's content). What was fetched is never echoed back: a value
fetched by reference that fails validation is refused at the reference, with its error code only
(:func:`service.inputs.locate`).

DESIGN CHOICE: the fetch runs on an asyncio event loop of its own (``asyncio.run``) under one
``asyncio.timeout``: httpx's timeouts are per phase (connect, each read), and only a deadline
around the whole exchange bounds its sum. The route that calls it is a plain ``def`` (run on
Starlette's thread pool), where no loop is running.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import logging
import socket
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import httpx

from rayduff_kernels.validation import ErrorCode
from service.config import Settings
from service.problems import Problem, field_error

__all__ = ["ReferencePolicy", "fetch_reference", "REFUSED", "OFF"]

log = logging.getLogger("rayduff.service")

#: The one message of every refused reference (references on).
REFUSED = ("this reference could not be used: inputs by reference must name a JSON document (200, "
           "application/json, within this service's size and time limits) on a host this service allows")
#: The message of a reference to a service that takes none.
OFF = "inputs by reference are turned off on this service; give the value in-line"

_JSON_TYPES = ("application/json", "text/json")

#: DESIGN CHOICE: names are resolved on threads of this pool, not the event loop's default executor,
#: which ``asyncio.run`` waits for at its end: a resolver that hangs past the deadline must not
#: hold the request with it (its thread finishes on its own; the pool is small and shared).
_RESOLVER = ThreadPoolExecutor(max_workers=4, thread_name_prefix="rayduff-reference-resolve")

IPAddress = ipaddress.IPv4Address | ipaddress.IPv6Address
IPNetwork = ipaddress.IPv4Network | ipaddress.IPv6Network


@dataclass(frozen=True)
class ReferencePolicy:
    """What references may name and how much of them is read (from :class:`Settings`)."""

    enabled: bool = False
    hosts: frozenset[str] = frozenset()
    networks: tuple[IPNetwork, ...] = ()
    deadline_s: float = 10.0
    max_bytes: int = 1_000_000

    @classmethod
    def from_settings(cls, s: Settings) -> "ReferencePolicy":
        return cls(enabled=s.input_references == "on", hosts=s.reference_host_set, networks=s.reference_network_list,
                   deadline_s=float(s.reference_timeout), max_bytes=s.max_request_bytes)

    def address_allowed(self, address: IPAddress) -> bool:
        """A global unicast address, or one of :attr:`networks` (listed explicitly)."""
        if any(address in net for net in self.networks if net.version == address.version):
            return True
        if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
            return self.address_allowed(address.ipv4_mapped)  # ::ffff:127.0.0.1 is 127.0.0.1
        special = (address.is_loopback or address.is_private or address.is_link_local or address.is_multicast
                   or address.is_reserved or address.is_unspecified)
        return address.is_global and not special


class _Refused(Exception):
    """Why a reference was refused: for the server log only, never for the client."""


def _problem(field: str, message: str, code: ErrorCode) -> Problem:
    return Problem(422, f"{field}: {message}", type="input-reference", field=field,
                   errors=[field_error(field, message, code)])


def fetch_reference(name: str, href: str, media_type: str | None, policy: ReferencePolicy) -> Any:
    """The JSON value at ``href`` (input ``name``); else a 422 problem naming ``inputs.NAME.href``:
    :data:`OFF` when references are off, :data:`REFUSED` for anything else that goes wrong."""
    field = f"inputs.{name}.href"
    if not policy.enabled:
        raise _problem(field, OFF, "not_allowed")
    if media_type is not None and media_type.split(";")[0].strip().lower() not in _JSON_TYPES:
        # the client's own words, not the target's: said as they are
        raise _problem(f"inputs.{name}.type", f"this input is JSON; a reference of type {media_type!r} cannot be read",
                       "invalid_value")
    try:
        return asyncio.run(_fetch(href, policy))
    except _Refused as why:
        log.info("input reference of %s refused: %s", name, why)
    except (TimeoutError, httpx.HTTPError, OSError, ValueError) as exc:  # ValueError: a name IDNA cannot encode
        log.info("input reference of %s refused: %s", name, type(exc).__name__)
    raise _problem(field, REFUSED, "not_allowed")


async def _fetch(href: str, policy: ReferencePolicy) -> Any:
    async with asyncio.timeout(policy.deadline_s):
        url = _checked_url(href, policy)
        address = await _checked_address(url, policy)
        return await _read(url, address, policy)


def _checked_url(href: str, policy: ReferencePolicy) -> httpx.URL:
    try:
        url = httpx.URL(href)
    except (httpx.InvalidURL, TypeError):
        raise _Refused("not a URL") from None
    if url.scheme not in ("http", "https") or not url.host:
        raise _Refused("not an http(s) URL with a host")
    if url.userinfo:
        raise _Refused("credentials in the URL")
    if url.host.lower().rstrip(".") not in policy.hosts:
        raise _Refused(f"host {url.host!r} is not on the allow-list")
    return url


async def _checked_address(url: httpx.URL, policy: ReferencePolicy) -> IPAddress:
    """The address to connect to: the host resolved once, each address it has checked."""
    port = url.port or (443 if url.scheme == "https" else 80)
    infos = await asyncio.get_running_loop().run_in_executor(
        _RESOLVER, lambda: socket.getaddrinfo(url.host, port, type=socket.SOCK_STREAM))
    addresses = [ipaddress.ip_address(info[4][0].split("%")[0]) for info in infos]
    if not addresses:
        raise _Refused("the host resolved to no address")
    bad = [a for a in addresses if not policy.address_allowed(a)]
    if bad:
        raise _Refused(f"host {url.host!r} resolved to {', '.join(map(str, bad))}, not allowed")
    return addresses[0]


async def _read(url: httpx.URL, address: IPAddress, policy: ReferencePolicy) -> Any:
    # the checked address in the URL; the name in the Host header and the TLS server name (httpcore's
    # sni_hostname request extension, which also names the host the certificate is checked for)
    host_header = url.host if url.port is None else f"{url.host}:{url.port}"
    target = url.copy_with(host=str(address))
    extensions = {"sni_hostname": url.host} if url.scheme == "https" else {}
    async with httpx.AsyncClient(trust_env=False, follow_redirects=False, timeout=policy.deadline_s) as client:
        request = client.build_request("GET", target, headers={"Host": host_header, "Accept": "application/json",
                                                                   "Accept-Encoding": "identity"},
                                       extensions=extensions)
        response = await client.send(request, stream=True)
        try:
            if response.status_code != 200:
                raise _Refused(f"HTTP {response.status_code}")
            media = response.headers.get("content-type", "").split(";")[0].strip().lower()
            if media not in _JSON_TYPES and not media.endswith("+json"):
                raise _Refused(f"content type {media!r}")
            if response.headers.get("content-encoding", "identity").strip().lower() != "identity":
                # the size cap counts the bytes read: a compressed body would decode past it
                raise _Refused("a content encoding")
            declared = response.headers.get("content-length")
            if declared is not None and declared.isdigit() and int(declared) > policy.max_bytes:
                raise _Refused(f"Content-Length {declared} over {policy.max_bytes}")
            body = bytearray()
            async for part in response.aiter_raw():
                body += part
                if len(body) > policy.max_bytes:
                    raise _Refused(f"more than {policy.max_bytes} bytes")
        finally:
            await response.aclose()
    try:
        return json.loads(bytes(body))
    except ValueError:
        raise _Refused("not JSON") from None
