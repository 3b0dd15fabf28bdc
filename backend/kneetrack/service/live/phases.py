"""Which phase request (:class:`~kneetrack.vocab.PhaseRequest`) a live session accepts in which
:class:`~kneetrack.vocab.Phase`, in one table, and the 409 words for a request that does not fit.

Conditions that are not about the phase (a still result for AA, a calibration to accept or use,
samples to store) are checked by the session's handlers after this table."""

from __future__ import annotations

from dataclasses import dataclass

from kneetrack.errors import KneetrackError
from kneetrack.vocab import Phase, PhaseRequest


class PhaseConflict(KneetrackError):
    """A phase request that does not fit the current phase (-> HTTP 409)."""


@dataclass(frozen=True)
class Rule:
    """The phases a request is allowed in, and what to say otherwise (``{phase}``: the current one)."""

    allowed: frozenset[Phase]
    refusal: str


def _all_but(*phases: Phase) -> frozenset[Phase]:
    return frozenset(Phase) - frozenset(phases)


RULES: dict[PhaseRequest, Rule] = {
    PhaseRequest.STILL: Rule(_all_but(Phase.LIVE, Phase.CALIBRATING, Phase.STOPPING),
                             "cannot start Still while the session is {phase}; stop it first."),
    PhaseRequest.AA: Rule(frozenset({Phase.STILL_DONE}),
                          "the AA-rotation comes after 10 s of still standing: press Still first."),
    PhaseRequest.ACCEPT: Rule(frozenset({Phase.REVIEW}),
                              "there is no calibration waiting for review; run Still and AA first."),
    # also the way out of a timed step (still, AA) that cannot finish, e.g. the sensors stopped
    PhaseRequest.REDO: Rule(frozenset({Phase.REVIEW, Phase.STILL_DONE, Phase.IDLE, Phase.READY,
                                       Phase.MOTION_CALIBRATING, Phase.STILL, Phase.AA}),
                            "cannot redo the calibration while the session is {phase}."),
    PhaseRequest.MOTION: Rule(_all_but(Phase.LIVE, Phase.STILL, Phase.AA, Phase.CALIBRATING,
                                       Phase.MOTION_CALIBRATING, Phase.STOPPING),
                              "cannot calibrate from the motion while the session is {phase}."),
    PhaseRequest.LIVE: Rule(_all_but(Phase.STILL, Phase.AA, Phase.CALIBRATING, Phase.STOPPING),
                            "cannot go live while the session is {phase}."),  # live while live: nothing to do
    PhaseRequest.STOP: Rule(_all_but(Phase.STOPPING), "the session is already being stopped."),
}

# a restart in the middle of these: the coach must start that step again (the session reopens idle)
INTERRUPTED_BY_RESTART = frozenset({Phase.STILL, Phase.STILL_DONE, Phase.AA, Phase.CALIBRATING,
                                    Phase.MOTION_CALIBRATING, Phase.STOPPING})
# phases a session may be closed in and reopened from its directory with nothing lost (the hub
# evicts idle sessions in these); the others hold work in memory (a still result, an estimator)
RESTING = frozenset(Phase) - INTERRUPTED_BY_RESTART - {Phase.LIVE}


def check(request: PhaseRequest, phase: Phase) -> None:
    """Raise :class:`PhaseConflict` if ``request`` is not allowed in ``phase``."""
    rule = RULES[request]
    if phase not in rule.allowed:
        raise PhaseConflict(rule.refusal.format(phase=phase.value))
