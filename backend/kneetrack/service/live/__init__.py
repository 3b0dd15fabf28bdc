"""Live treadmill feedback: gateway ingest, phases, fan-out to viewers (issue 6).

``routes.router`` holds the endpoints; ``hub.LiveHub`` is created once per app as
``app.state.live_hub``. Wire format: docs/protocol.md.
"""

from kneetrack.service.live.hooks import Hooks
from kneetrack.service.live.hub import LiveHub

__all__ = ["LiveHub", "Hooks"]
