"""Tests of :mod:`semgraph.viz` (a package, so that module names such as ``test_segmentation`` here cannot
clash with a test of the same file name in another folder of ``tests/``)."""
