"""The run's report (Jinja2 templates) and the evaluations that need the whole stack below it:
the adaptation curve (models adapted and scored) and the mouth-cue agreement (Rhubarb's cues
from each source).
"""
