"""Which sessions vouch for the places they set (light: the store's reader imports it, the question path too).

The integrity check (ltmem.memory.integrity) leaves a place set by one sighting out of its anchors until the
place is seen again when the session that set it does not vouch for its frame: one the check could not verify,
or one verified with an estimated shift of tau_align or more that was not significant. Had such a session been
misaligned, its places would make the healthy session after it look misaligned instead.
"""

from __future__ import annotations

from typing import Any

from ..config import AlignmentConfig
from ..models import IntegrityStatus


def vouches(details: dict[str, Any], config: AlignmentConfig) -> bool:
    """Whether a session's recorded outcome (`IntegrityCheck.details`) vouches for the places it alone set: it was
    checked, and, if verified, its estimated shift stays below tau_align. A verified session whose estimate reaches
    tau was not shown misaligned, but neither was it shown aligned: too few or too noisy anchors for significance."""
    status = details.get("status")
    if status == IntegrityStatus.UNVERIFIABLE.value:
        return False
    return status != IntegrityStatus.VERIFIED.value or float(details.get("shift_m") or 0.0) < config.tau_align_m
