"""Who is asking: the client's address behind a known number of trusted reverse proxies.

Each proxy appends the address it received the request from to ``X-Forwarded-For``; with
``hops`` proxies in front of the app, the client is the ``hops``-th entry from the right (the
entries to its left were written by the client itself and prove nothing). With no proxy the
header is ignored and ``REMOTE_ADDR`` is the client.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["client_address"]


def client_address(meta: Mapping[str, str], *, proxy_hops: int = 0) -> str:
    """Return the client's address from a request's ``META``, trusting ``proxy_hops`` proxies.

    >>> client_address({"REMOTE_ADDR": "10.0.0.2", "HTTP_X_FORWARDED_FOR": "6.6.6.6, 1.2.3.4"},
    ...                proxy_hops=1)
    '1.2.3.4'
    >>> client_address({"REMOTE_ADDR": "10.0.0.2", "HTTP_X_FORWARDED_FOR": "6.6.6.6"})
    '10.0.0.2'
    """
    if proxy_hops < 0:
        raise ValueError(f"proxy_hops must be >= 0, got {proxy_hops}")
    remote = meta.get("REMOTE_ADDR", "")
    if proxy_hops == 0:
        return remote
    forwarded = [a.strip() for a in meta.get("HTTP_X_FORWARDED_FOR", "").split(",") if a.strip()]
    if len(forwarded) < proxy_hops:
        return remote  # fewer entries than proxies: a request that bypassed them
    return forwarded[-proxy_hops]
