"""The coach's session service: a FastAPI app over SQLAlchemy storage.

Layers: ``api/routes`` (thin HTTP) -> ``crud`` / ``uploads`` / ``jobs`` (services) ->
``processing`` (calls the kneetrack core) and ``storage`` (files on disk).
Build the app with :func:`kneetrack.service.app.create_app`.
"""
