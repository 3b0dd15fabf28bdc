"""Live sessions shared by several server processes (a club's deployment, ``Settings.broker_url``
set): a lease per session in Redis (:mod:`.lease`), viewer messages through Redis pub/sub
(:mod:`.bus`), requests that reach the owner and the gateway's handover (:mod:`.owner`).
Unset, none of this runs: one process holds every session (docs/live.md)."""

from kneetrack.service.live.cluster.bus import Bus, LocalBus, RedisBus
from kneetrack.service.live.cluster.owner import Cluster, NotOwner, OwnerUnreachable

__all__ = ["Bus", "Cluster", "LocalBus", "NotOwner", "OwnerUnreachable", "RedisBus"]
