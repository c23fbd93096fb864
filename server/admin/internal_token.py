"""The credential with which one server process opens another's live view (the relay).

The processes on one database share a secret (``COACHABLE_INTERNAL_SECRET``), which never
crosses the network. To watch a session another process holds, the dashboard's process signs
a token ``<expires>.<mac>``, the HMAC-SHA256 under that secret of the holding process's id, the
participant's id and the expiry, and sends it in the ``X-Coachable-Internal`` header of the live
view's WebSocket on the holder's internal address. The holder accepts it in place of a
researcher's session for that one participant's live view, on itself, until it expires: a
token read off the wire opens nothing else, nowhere else, and for ``TOKEN_TTL`` seconds at most.
"""

from __future__ import annotations

import hashlib
import hmac

HEADER = "x-coachable-internal"
TOKEN_TTL = 30.0
"""Seconds a token is valid: long enough for a connection and for the clocks of two machines
that NTP keeps within a few seconds, short for anyone who copies one."""


def _mac(secret: str, process_id: str, participant_id: int, expires: int) -> str:
    message = f"live-view\n{process_id}\n{participant_id}\n{expires}".encode()
    return hmac.new(secret.encode(), message, hashlib.sha256).hexdigest()


def sign(secret: str, process_id: str, participant_id: int, now: float) -> str:
    """A token that opens participant ``participant_id``'s live view on process ``process_id``
    until ``now`` plus ``TOKEN_TTL`` (seconds on the server's clock)."""
    expires = int(now + TOKEN_TTL)
    return f"{expires}.{_mac(secret, process_id, participant_id, expires)}"


def verify(
    secret: str | None, token: str | None, process_id: str, participant_id: int, now: float
) -> bool:
    """True if ``token`` was signed with ``secret`` for this process and participant and has
    not expired at ``now`` (False without a secret or a token)."""
    if not secret or not token or token.count(".") != 1:
        return False
    expires_text, mac = token.split(".")
    if not expires_text.isdigit() or len(expires_text) > 12:
        return False
    expires = int(expires_text)
    if not now <= expires <= now + 2 * TOKEN_TTL:  # a signer whose clock runs ahead
        return False
    return hmac.compare_digest(mac, _mac(secret, process_id, participant_id, expires))
