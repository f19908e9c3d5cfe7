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
