"""``kneetrack gateway``: real sensors to a live session.

* :mod:`.base` — the sensor-source interface and its registry (one module per sensor family in
  :mod:`.sources`: ``ngimu``, ``dot``, ``line``).
* :mod:`.clock`, :mod:`.aligner` — the core, no I/O: two device clocks on one time base, one rate,
  20 ms packets, gaps left out rather than filled in.
* :mod:`.status` — each sensor's battery, signal and rate as the ``status`` message.
* :mod:`.runner` — the asyncio glue: a source feeds the aligner, the aligner feeds the live
  session through :class:`kneetrack.service.live.gateway.Gateway` (the ``kneetrack stream`` client).
"""
