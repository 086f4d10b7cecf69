"""Models: loading from the library, a file and bytes; refusals carry the
library's status and message; handles close once."""
import dataclasses

import pytest
from conftest import BAD_MODELS, FIXTURE_MODEL

import citra
from citra import CitraError, Status


def test_default_model_is_the_embedded_control_itra(lib_available):
    with citra.Model.default() as m:
        assert m.variant == "control-itra"
        r = citra.Raster.standard()   # and, beyond it, the lanes running against the ego
        assert m.info.raster == dataclasses.replace(r, channels=r.channels + ("oncoming_lanes",))
        assert m.info.recurrent_size > 0 and m.info.latent_size > 0 and m.info.max_speed > 0
    assert m.closed


def test_file_and_bytes_load_the_same_model(fixture_model):
    same = citra.Model.from_bytes(FIXTURE_MODEL.read_bytes())
    assert same.variant == fixture_model.variant == "fixture" and same.info == fixture_model.info
    assert same.info.recurrent_size == 32 and same.info.latent_size == 4   # onnx/scripts/make_fixture_model.py


@pytest.mark.parametrize("name, status, words", [
    ("bad_dt.onnx", Status.MODEL_MISMATCH, "dt"),
    ("missing_input.onnx", Status.MODEL_MISMATCH, "target_speed_mask"),
    ("fixed_batch.onnx", Status.MODEL_MISMATCH, "batch"),
])
def test_models_that_break_the_contract_are_refused_naming_the_field(lib_available, name, status, words):
    with pytest.raises(CitraError) as e:
        citra.Model.load(BAD_MODELS / name)
    assert e.value.status == status and words in e.value.message
    assert str(BAD_MODELS / name) in str(e.value)


def test_unreadable_models_say_why(lib_available, tmp_path):
    with pytest.raises(CitraError) as e:
        citra.Model.load(tmp_path / "missing.onnx")
    assert e.value.status == Status.IO
    (tmp_path / "junk.onnx").write_bytes(b"not a protobuf at all")
    with pytest.raises(CitraError) as e:
        citra.Model.load(tmp_path / "junk.onnx")
    assert e.value.status == Status.MODEL_FORMAT
    with pytest.raises(CitraError) as e:
        citra.Model.from_bytes(b"not a protobuf at all")
    assert e.value.status == Status.MODEL_FORMAT


def test_a_closed_model_refuses_calls(fixture_model, junction):
    m = citra.Model.load(FIXTURE_MODEL)
    m.close()
    m.close()                                   # idempotent
    with pytest.raises(CitraError) as e:
        citra.Scene(junction, m)
    assert e.value.status == Status.INVALID_HANDLE


def test_scenes_keep_their_model_alive(junction):
    m = citra.Model.load(FIXTURE_MODEL)
    sc = citra.Scene(junction, m)
    a = sc.add_agent((20.0, 58.4, 0.0, 5.0))
    m.close()                                   # the library holds its own reference
    sc.step()
    assert sc.agent(a).state.x > 20.0


def test_runtime_options_are_applied_and_read_back(lib_available, fixture_model):
    assert fixture_model.options == citra.ModelOptions()          # the library's defaults: one thread
    opts = citra.ModelOptions(intra_op_threads=2, optimization_level=citra.OptimizationLevel.BASIC,
                              allow_spinning=False)
    m = citra.Model.load(FIXTURE_MODEL, opts)
    assert m.options == opts
    assert citra.Model.from_bytes(FIXTURE_MODEL.read_bytes(), opts).options == opts
    with pytest.raises(CitraError) as e:
        citra.Model.load(FIXTURE_MODEL, citra.ModelOptions(intra_op_threads=5000))
    assert e.value.status == Status.INVALID_ARGUMENT and "intra_op_threads" in e.value.message
