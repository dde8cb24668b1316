"""posetrack-bench evaluation server: REST API, database, queue workers and the embedded demo.

Layers, from the outside in: ``api`` (thin FastAPI routes) and ``cli`` call ``services`` (every
business rule: quotas, lifecycle, leaderboards), which use ``models`` (SQLAlchemy 2), ``storage``
(uploads, zip checks, GT files) and the evaluator library. ``worker`` holds the Celery app and the
embedded in-process worker; both run the same service functions.
"""

import gc

# The server's processes (serve, Celery workers, the CLI) import a few hundred modules at start
# and keep most of what they build for their lifetime. With the default thresholds (700, 10, 10)
# the collector walked that heap over and over while it grew (`python bench/startup_cpu.py` prints
# the start-up CPU with these thresholds and with the defaults). Collections stay, less often;
# objects are freed by reference counting as before, only cycles wait longer.
gc.set_threshold(50_000, 20, 100)
