"""Inference: the Detector, its backends (one table: :mod:`.registry`), ``auto``'s choice, ONNX export,
int8 quantization, prediction runs over files."""
