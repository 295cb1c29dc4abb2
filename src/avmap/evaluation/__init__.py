"""Evaluation (paper 4): ACC and normalised MSE per FAP, the default methods' choice, bootstrap
intervals, corpus statistics.
"""
