"""Outputs: the report (Jinja2 templates), its player, renders (GIF / MP4 / PNG), MPEG-4 FAP
files, Rhubarb and ARKit exports, the headless browser.
"""
