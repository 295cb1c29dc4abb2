"""Evaluation (paper 4): ACC and normalised MSE per FAP, delays, bootstrap intervals, corpus
statistics.
"""
