"""posetrack-bench evaluation server: REST API, database, queue workers and the embedded demo.

Layers, from the outside in: ``api`` (thin FastAPI routes) and ``cli`` call ``services`` (every
business rule: quotas, lifecycle, leaderboards), which use ``models`` (SQLAlchemy 2), ``storage``
(uploads, zip checks, GT files) and the evaluator library. ``worker`` holds the Celery app and the
embedded in-process worker; both run the same service functions.
"""
