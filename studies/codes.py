"""Completion codes: short, easy to type, unforgeable.

A code is an HMAC-SHA256 of the study slug and the participant's token under the study's
secret, truncated to 50 bits and written in Crockford base32 (no I, L, O, U: nothing to
misread), in two groups of five: ``7KQ2M-X9RTD``. Without the secret a guess succeeds with
probability 2**-50; binding the slug means a code from one study never verifies in
another even if secrets were reused.
"""

from __future__ import annotations

import hashlib
import hmac

__all__ = ["completion_code", "verify_code", "normalize_code"]

_ALPHABET = "0123456789ABCDEFGHJKMNPQRSTVWXYZ"
_N_CHARS = 10
_CONFUSABLE = str.maketrans({"I": "1", "L": "1", "O": "0", "U": "V"})


def completion_code(*, secret: str, study_slug: str, participant_token: str) -> str:
    """Return the completion code of a participant, e.g. ``'7KQ2M-X9RTD'``."""
    if not secret:
        raise ValueError("`secret` must be a non-empty string")
    message = f"kinopsis-completion:{study_slug}:{participant_token}".encode()
    digest = int.from_bytes(hmac.new(secret.encode(), message, hashlib.sha256).digest()[:8], "big")
    digest >>= 64 - 5 * _N_CHARS
    chars = []
    for _ in range(_N_CHARS):
        chars.append(_ALPHABET[digest & 31])
        digest >>= 5
    code = "".join(reversed(chars))
    return f"{code[:5]}-{code[5:]}"


def normalize_code(code: str) -> str:
    """Upper-case, drop separators and spaces, map look-alike letters (O->0, I/L->1)."""
    cleaned = "".join(ch for ch in str(code).upper() if ch.isalnum()).translate(_CONFUSABLE)
    return f"{cleaned[:5]}-{cleaned[5:]}" if len(cleaned) == _N_CHARS else cleaned


def verify_code(code: str, *, secret: str, study_slug: str, participant_token: str) -> bool:
    """Return whether ``code`` is the participant's completion code (constant time)."""
    expected = completion_code(secret=secret, study_slug=study_slug, participant_token=participant_token)
    return hmac.compare_digest(normalize_code(code), expected)
