"""Benchmarks against the shared ground-truth characters (``../shared/assets``).

``benchmarks.accuracy``: joint-placement error per character; ``benchmarks.variants``: lowered-arm
variants of the T-pose characters, posed with the artists' own skin weights.
"""
