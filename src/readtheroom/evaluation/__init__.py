"""Evaluation: annotator agreement, Stage I and Stage II metrics, reports, review."""
