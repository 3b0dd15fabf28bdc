"""The table of which phase request a live session accepts in which phase."""

from __future__ import annotations

import pytest

from kneetrack.service.live.phases import RULES, PhaseConflict, check
from kneetrack.vocab import Phase, PhaseRequest


def test_every_request_has_a_rule():
    assert set(RULES) == set(PhaseRequest)


@pytest.mark.parametrize(("request_", "phase", "allowed"), [
    (PhaseRequest.STILL, Phase.IDLE, True), (PhaseRequest.STILL, Phase.REVIEW, True),
    (PhaseRequest.STILL, Phase.LIVE, False), (PhaseRequest.STILL, Phase.CALIBRATING, False),
    (PhaseRequest.AA, Phase.STILL_DONE, True), (PhaseRequest.AA, Phase.IDLE, False),
    (PhaseRequest.ACCEPT, Phase.REVIEW, True), (PhaseRequest.ACCEPT, Phase.READY, False),
    (PhaseRequest.REDO, Phase.MOTION_CALIBRATING, True), (PhaseRequest.REDO, Phase.LIVE, False),
    (PhaseRequest.MOTION, Phase.STOPPED, True), (PhaseRequest.MOTION, Phase.AA, False),
    (PhaseRequest.LIVE, Phase.LIVE, True), (PhaseRequest.LIVE, Phase.STOPPING, False),
    (PhaseRequest.STOP, Phase.LIVE, True), (PhaseRequest.STOP, Phase.STOPPING, False),
])
def test_allowed_or_refused_with_the_phase_named(request_, phase, allowed):
    if allowed:
        check(request_, phase)
        return
    with pytest.raises(PhaseConflict) as err:
        check(request_, phase)
    assert "{" not in str(err.value)


def test_refusal_words():
    with pytest.raises(PhaseConflict, match=r"^cannot start Still while the session is live; stop it first\.$"):
        check(PhaseRequest.STILL, Phase.LIVE)
    with pytest.raises(PhaseConflict, match=r"^the session is already being stopped\.$"):
        check(PhaseRequest.STOP, Phase.STOPPING)
