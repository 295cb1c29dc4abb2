"""Outputs of a FAP stream: renders (GIF / MP4 / PNG) and the HTML player, MPEG-4 FAP files,
Rhubarb and ARKit exports, the headless browser.
"""
