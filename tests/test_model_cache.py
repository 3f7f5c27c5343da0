"""The on-disk cache of the built default model (anklecore.compiled.cached_object): the model is
stored (a model that cannot be pickled is silently not cached, which once made every command
rebuild it, ~1.7 s), and the loaded model is the same model."""
import numpy as np

from anklecore.compiled import cached_object


def test_the_default_model_is_stored_and_loads_as_the_same_model(model, tmp_path):
    first = cached_object("ankle_model", "test" * 10, lambda: model, cache_dir=tmp_path)
    assert first is model and len(list(tmp_path.glob("ankle_model_*.pickle"))) == 1
    loaded = cached_object("ankle_model", "test" * 10, lambda: None, cache_dir=tmp_path)
    assert loaded is not None and loaded is not model
    assert loaded.data_hash == model.data_hash and loaded.ligament_names == model.ligament_names
    q = np.radians([12.0, -7.0])
    for a, b in zip(loaded.f_static(q, model.p_nominal), model.f_static(q, model.p_nominal)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
