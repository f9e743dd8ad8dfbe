"""Virtual Coach HTTP service: uploads, processing jobs, references and results.

Three thin layers: ``api`` (HTTP only), ``services`` (use cases, no FastAPI), ``repository``
(every SQL statement). ``service`` imports ``coach_core``; never the other way round.
"""
