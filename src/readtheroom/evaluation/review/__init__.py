"""The review page: ``ReviewServer`` serves one run directory to the expert."""

from readtheroom.evaluation.review.server import ReviewApp, ReviewServer

__all__ = ["ReviewApp", "ReviewServer"]
