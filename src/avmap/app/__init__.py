"""The use cases, above every stage: the trained model set and what a user does with it
(synthesis from a recording, adaptation to a new voice or face), the command lines (``avmap``,
the ``rhubarb`` drop-in) and the kernel warm-up.
"""
