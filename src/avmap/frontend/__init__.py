"""The front end (paper 3.1): motion capture to FAPs, audio to MFCCs, both to 100 fps frames
and 13-frame windows.
"""
