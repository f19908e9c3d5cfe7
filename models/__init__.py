"""GAIP networks, training and ONNX export (PyTorch). Never imported by the Blender extension.

This package file deliberately imports nothing: the torch modules are imported by their users
(`python -m models.train`, `python -m models.export`, tests).
"""
