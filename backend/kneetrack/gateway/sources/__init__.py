"""One module per sensor family, each registering a :class:`kneetrack.gateway.base.SourceFamily`."""
