"""The tiny test model (devtools/tiny_model.py) as a session fixture: `from onnx_fixture import tiny_model`
in a test module. The model and take generators are re-exported for tests that call them directly."""
import pytest

from gaip_mocap.devtools.tiny_model import (build_tiny_module, export_tiny_model, random_take,  # noqa: F401
                                            write_random_take)


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    """(onnx_path, card_path) of the tiny model, exported once per test session."""
    pytest.importorskip("torch")
    return export_tiny_model(tmp_path_factory.mktemp("tiny_model"))


@pytest.fixture(scope="session")
def tiny_pair(tiny_model, tmp_path_factory):
    """(pose onnx, pose card, translation onnx): the tiny model whose card names a tiny translation graph
    (devtools/tiny_translation.py, random weights)."""
    from gaip_mocap.devtools.tiny_translation import export_tiny_pair
    return export_tiny_pair(tmp_path_factory.mktemp("tiny_pair"), *tiny_model)
