"""Bad trained-module files and run directories: clear errors naming the file (issue 8)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

import armbench
from armbench.errors import MethodError, StoreError
from armbench.methods.base import load_method
from armbench.sweep.plan import module_file, safe_name


@pytest.fixture()
def module(tmp_path, lasa):
    return armbench.get_method("dmp")().fit(lasa["Angle"]).save(tmp_path / "dmp.npz")


def test_round_trip_is_exact(module, lasa):
    m = load_method(module)
    fresh = armbench.get_method("dmp")().fit(lasa["Angle"])
    x = np.array([[-40.0, 0.0]])
    m.reset(x, np.zeros((1, 2)))
    fresh.reset(x, np.zeros((1, 2)))
    np.testing.assert_array_equal(m.velocity(x, np.zeros((1, 2)), 0.0),
                                  fresh.velocity(x, np.zeros((1, 2)), 0.0))


def test_truncated_module(module):
    data = module.read_bytes()
    module.write_bytes(data[: len(data) // 2])
    with pytest.raises(MethodError, match="dmp.npz"):
        load_method(module)


def test_corrupted_bytes(module):
    data = bytearray(module.read_bytes())
    data[100:400] = b"\x00" * 300
    module.write_bytes(bytes(data))
    with pytest.raises(MethodError, match="dmp.npz"):
        load_method(module)


def test_foreign_npz_and_missing_file(tmp_path):
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.ones(3))
    with pytest.raises(MethodError, match="not an armbench trained module"):
        load_method(foreign)
    with pytest.raises(MethodError, match="no such"):
        load_method(tmp_path / "nope.npz")


def test_pickled_payload_is_refused(tmp_path):
    evil = tmp_path / "evil.npz"
    np.savez(evil, __meta__=np.array([{"format": "x"}], dtype=object))  # an object array
    with pytest.raises(MethodError):
        load_method(evil)


def test_unknown_method_and_bad_params_in_header(module, tmp_path):
    with zipfile.ZipFile(module) as z, np.load(module) as npz:
        meta = json.loads(npz["__meta__"].tobytes().decode())
        names = z.namelist()
    assert "__meta__.npy" in names
    for change, message in ((("method", "dmpp"), "unknown method"),
                            (("params", {"n_basis": "many", "bogus": 1}), "hyper-parameters")):
        bad = dict(meta)
        bad[change[0]] = change[1]
        with np.load(module) as npz:
            arrays = {k: npz[k] for k in npz.files}
        arrays["__meta__"] = np.frombuffer(json.dumps(bad).encode(), dtype=np.uint8)
        path = tmp_path / f"bad-{change[0]}.npz"
        np.savez(path, **arrays)
        with pytest.raises(MethodError, match=message):
            load_method(path)


def test_names_never_escape_their_folder(tmp_path):
    assert safe_name("../../etc/passwd") == "_.._etc_passwd"
    assert "/" not in safe_name("a/b") and not safe_name("..").startswith(".")
    p = module_file(tmp_path, "../evil", "../../x")
    assert tmp_path in p.parents


def test_a_truncated_store_is_a_clear_error(tmp_path):
    from armbench.sweep import read_results, sweep

    out = tmp_path / "run"
    sweep(methods="linear", shapes="Angle", scenarios="none", trials=2, sim="kinematic", out=out,
          workers=1, progress=False)
    db = out / "results.sqlite"
    for side in ("-wal", "-shm"):
        (out / f"results.sqlite{side}").unlink(missing_ok=True)
    db.write_bytes(db.read_bytes()[:1000])
    with pytest.raises(StoreError, match="corrupted"):
        read_results(out)
