"""The HTTP routes, one module a resource; :mod:`service.api` gathers them under ``/v1``."""
