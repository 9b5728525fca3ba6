"""Loading a crafted model or cache file never runs code (issue 13): pickles are refused unless trusted,
skops files with types outside the trusted list are refused before anything is built."""

from __future__ import annotations

import io
import json
import os
import pickle
import zipfile

import numpy as np
import pytest

from semgraph.properties.base import PropertyModel, PropertyModelError
from semgraph.properties.model_io import ModelFileError, read_model_file


class _Payload:
    """Unpickling this runs ``os.system`` (writes the marker file): the classic pickle exploit."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"echo pwned > {self.marker}",))


def _crafted_pickle(path, marker):
    with open(path, "wb") as fh:
        pickle.dump({"format": "semgraph-property-model", "version": 1, "model": _Payload(marker)}, fh)


def test_pickle_payload_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "marker"
    bad = tmp_path / "model.joblib"
    _crafted_pickle(bad, marker)
    # the payload really is live: unpickling it writes the marker (proves the test can fail)
    probe = tmp_path / "probe"
    _crafted_pickle(tmp_path / "probe.pkl", probe)
    with open(tmp_path / "probe.pkl", "rb") as fh:
        pickle.load(fh)
    assert probe.exists()
    with pytest.raises(PropertyModelError, match="allow_pickle"):
        PropertyModel.load(bad)
    with pytest.raises(ModelFileError):
        read_model_file(bad)
    assert not marker.exists()


def _crafted_skops(path, marker):
    """A skops file whose "model" is rebuilt by calling ``os.system("echo pwned > marker")`` (skops'
    constructor-from-reduce node): it runs the command if its types are trusted."""
    import skops.io as sio

    buf = io.BytesIO(sio.dumps({"format": "semgraph-property-model", "version": 2,
                                "model": (f"echo pwned > {marker}",)}))
    with zipfile.ZipFile(buf) as z:
        files = {n: z.read(n) for n in z.namelist()}
    schema = json.loads(files["schema.json"])
    args = schema["content"]["model"]  # a TupleNode holding the command string
    schema["content"]["model"] = {"__class__": "system", "__module__": "os",
                                  "__loader__": "ConstructorFromReduceNode", "content": args}
    files["schema.json"] = json.dumps(schema).encode()
    with zipfile.ZipFile(path, "w") as z:
        for n, b in files.items():
            z.writestr(n, b)


def test_skops_payload_with_untrusted_type_is_refused(tmp_path):
    import skops.io as sio

    # the payload is live: trusting every type in it runs the command (proves the test can fail)
    probe = tmp_path / "probe"
    _crafted_skops(tmp_path / "probe.skops", probe)
    data = (tmp_path / "probe.skops").read_bytes()
    sio.loads(data, trusted=sio.get_untrusted_types(data=data))
    assert probe.exists()

    marker = tmp_path / "marker"
    bad = tmp_path / "model.skops"
    _crafted_skops(bad, marker)
    with pytest.raises(ModelFileError, match="untrusted types os.system"):
        PropertyModel.load(bad)
    with pytest.raises(ModelFileError, match="untrusted types os.system"):
        read_model_file(bad)
    assert not marker.exists()


def test_protocol_cache_and_models_path_refuse_pickles(tmp_path, monkeypatch):
    from semgraph.evaluation import protocol as ep

    marker = tmp_path / "marker"
    crafted = tmp_path / "models.pkl"
    _crafted_pickle(crafted, marker)
    with pytest.raises(PropertyModelError, match="allow_pickle"):
        ep.evaluate_sequence({"building": "Stockholm", "sequence": "floor6_cloudy_a1", "models_path": str(crafted)})
    assert not marker.exists()
    # a crafted file at the cache's own (predictable) path is not unpickled either: it is ignored and
    # retrained (training is stubbed here), then replaced by a safe file
    calls = []

    def fake_train(**kwargs):
        calls.append(kwargs)
        from semgraph.ontology import load_ontology

        return ep.ProtocolModels(load_ontology("office"), {}, {"stub": True})

    monkeypatch.setattr(ep.models, "train_protocol_models", fake_train)
    path = ep.protocol_models_cache_path(tmp_path, ontology_source="office")
    path.parent.mkdir(parents=True, exist_ok=True)
    _crafted_pickle(path, marker)
    models = ep.load_or_train_models(cache=tmp_path, ontology_source="office")
    assert len(calls) == 1 and models.info == {"stub": True}
    assert not marker.exists()
    again = ep.load_or_train_models(cache=tmp_path, ontology_source="office")
    assert len(calls) == 1 and again.ontology == models.ontology


def test_protocol_models_round_trip_and_cache_key(tmp_path, monkeypatch):
    from semgraph.evaluation import protocol as ep
    from semgraph.ontology import load_ontology
    from semgraph.properties.doorway import DoorwayModel
    from semgraph.properties.laser_features import FEATURE_NAMES
    from semgraph.properties.shape_size import ShapeModel, SizeModel

    rng = np.random.default_rng(1)
    X = rng.normal(size=(60, len(FEATURE_NAMES)))
    shape = ShapeModel(cv=3).fit(X, ["elongated", "square", "rectangular"] * 20)
    size = SizeModel(cv=3).fit(X, ["small", "medium", "large"] * 20)
    door = DoorwayModel(cv=3).fit(X, np.arange(60) % 3 == 0)
    from semgraph.properties.room_extent import RoomExtentModel

    Xe = rng.normal(size=(30, 4))
    extent = RoomExtentModel().fit(Xe, ["medium", "large", "small"] * 10)
    Xf = rng.normal(size=(30, 7))
    fused = RoomExtentModel(reading_values=("small", "medium", "large")).fit(Xf, ["medium", "large", "small"] * 10)
    joint = load_ontology("office")
    models = ep.ProtocolModels(load_ontology("office"), {"shape": shape, "size": size}, {"n_beams": 180},
                               doorway_model=door, joint_connectivity=joint, room_extent_models={"size": extent},
                               fused_geometry_models={"size": fused}, connectivity_variants={"former": joint})
    path = ep.save_protocol_models(models, tmp_path / "m.skops")
    back = ep.load_protocol_models(path)
    assert back.ontology == models.ontology and back.info == {"n_beams": 180}
    for k in ("shape", "size"):
        assert np.allclose(back.laser_models[k].predict_proba(X), models.laser_models[k].predict_proba(X))
    # regression: a cached copy used to lose the doorway model (the mapper then fell back to its rule-based
    # door detector) and the joint-connectivity ontology, so a cache hit ran a different pipeline
    assert back.doorway_model is not None and back.joint_connectivity == joint
    assert back.connectivity_variants == {"former": joint}     # the connectivity ablations' ontologies too
    assert np.allclose(back.doorway_model.predict_proba(X), door.predict_proba(X))
    # the room-extent models too (read as a trusted semgraph type, never unpickled)
    assert np.allclose(back.room_extent_models["size"].predict_likelihood(Xe), extent.predict_likelihood(Xe))
    # and the fused ones, with the value order of their reading columns
    back_fused = back.fused_geometry_models["size"]
    assert back_fused.fused and tuple(back_fused.reading_values) == ("small", "medium", "large")
    assert np.allclose(back_fused.predict_likelihood(Xf), fused.predict_likelihood(Xf))
    bare = ep.load_protocol_models(ep.save_protocol_models(ep.ProtocolModels(joint, {}, {}), tmp_path / "b.skops"))
    assert bare.doorway_model is None and bare.joint_connectivity is None and bare.room_extent_models == {}
    assert bare.fused_geometry_models == {} and bare.connectivity_variants == {}
    # the cache key changes with the arguments and with the training data
    p1 = ep.protocol_models_cache_path(tmp_path, ontology_source="office")
    assert p1 != ep.protocol_models_cache_path(tmp_path, ontology_source="learned")
    data = tmp_path / "data"
    (data / "cold").mkdir(parents=True)
    (data / "cold" / "nodes.dat").write_text("1 0 0.0 0.0\n")
    monkeypatch.setenv("SEMGRAPH_DATA", str(data))
    k1 = ep.protocol_models_cache_path(tmp_path, ontology_source="office")
    (data / "cold" / "nodes.dat").write_text("1 0 0.0 0.5\n")
    assert ep.protocol_models_cache_path(tmp_path, ontology_source="office") != k1
