"""The models (paper 2.1, 3.2, 3.3 a): HMM numerics, the Fused HMM, the visual and audio
clustering into subsets, training, the model bank, the model files and the mouth-shape
classifier.
"""
