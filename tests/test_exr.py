"""Table files: bit-exact round trips, a second reader, and refusal of foreign or damaged files."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from fibertab.io import exrio, schema
from fibertab.errors import CorruptFileError, ForeignFileError, FormatVersionError, TableFileError
from fibertab.tabulate import make_spec, tabulate


def test_round_trip_is_bit_exact(small_tab, small_table_path):
    tf = exrio.read_table(small_table_path)
    for name in ("diffuse", "specular"):
        assert tf.channels[name].dtype == np.float32
        assert np.array_equal(tf.channels[name].view(np.uint32), small_tab.channels[name].view(np.uint32))
    assert tf.shape == tuple(a.count for a in small_tab.spec.axes)


def test_json_document_intact(small_tab, small_table_path):
    import OpenEXR

    raw = OpenEXR.File(str(small_table_path), header_only=True).header()[schema.JSON_ATTRIBUTE]
    doc = json.loads(raw)
    assert doc["format"] == "fibertab" and doc["format_version"] == schema.FORMAT_VERSION
    assert doc["model"]["name"] == "hast2006"
    assert doc["model"]["parameters"] == small_tab.spec.params.as_dict()
    for stored, axis in zip(doc["axes"], small_tab.spec.axes):
        assert stored["name"] == axis.name
        assert stored["samples"] == [float(v) for v in axis.samples]  # exact float64 values
    assert doc["layout"]["width"] * doc["layout"]["height"] == small_tab.spec.cells


def test_half_precision_round_trip(tmp_path, runtime):
    spec = make_spec("banks1994", theta_l=6, phi_l=6, theta_v=6, phi_e=6, precision="half")
    tab = tabulate(spec, runtime)
    assert tab.channels["diffuse"].dtype == np.float16
    path = exrio.write_table(tmp_path / "half.exr", tab)
    tf = exrio.read_table(path)
    assert tf.channels["specular"].dtype == np.float16
    assert np.array_equal(tf.channels["specular"], tab.channels["specular"])
    assert tf.meta["pixel_type"] == "float16"


def test_second_program_reads_header_and_pixels(small_tab, small_table_path):
    oiio = pytest.importorskip("OpenImageIO")
    inp = oiio.ImageInput.open(str(small_table_path))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    height, width = small_tab.spec.image_shape
    assert (spec.width, spec.height, spec.nchannels) == (width, height, 2)
    assert sorted(spec.channelnames) == ["diffuse", "specular"]
    assert json.loads(spec.getattribute("fibertab"))["model"]["name"] == "hast2006"
    assert spec.getattribute("fibertab:model") == "hast2006"
    pixels = inp.read_image(format="float")
    inp.close()
    order = list(spec.channelnames)
    for name in ("diffuse", "specular"):
        assert np.array_equal(pixels[:, :, order.index(name)], small_tab.channels[name])


@pytest.mark.skipif(shutil.which("exrheader") is None, reason="Debian's openexr tools are not installed")
def test_exrheader_shows_the_schema(small_table_path):
    out = subprocess.run(["exrheader", str(small_table_path)], capture_output=True, text=True, check=True).stdout
    assert "fibertab:model (type string): \"hast2006\"" in out
    assert "diffuse, 32-bit floating-point" in out and "specular, 32-bit floating-point" in out


def test_refuses_non_exr(tmp_path):
    p = tmp_path / "notes.exr"
    p.write_text("hello")
    with pytest.raises(ForeignFileError, match="not an OpenEXR file"):
        exrio.read_table(p)


def test_refuses_missing_file(tmp_path):
    with pytest.raises(TableFileError, match="does not exist"):
        exrio.read_table(tmp_path / "nope.exr")


def _write_raw(path, header, channels):
    import OpenEXR

    OpenEXR.File(header, channels).write(str(path))
    return path


def test_refuses_foreign_exr(tmp_path):
    img = np.zeros((4, 4), np.float32)
    p = _write_raw(tmp_path / "photo.exr", {}, {"R": img, "G": img, "B": img})
    with pytest.raises(ForeignFileError, match="not a fibertab table"):
        exrio.read_table(p)


def _doc_of(path):
    import OpenEXR

    return json.loads(OpenEXR.File(str(path), header_only=True).header()[schema.JSON_ATTRIBUTE])


def _rewrite(small_table_path, tmp_path, doc=None, raw=None, channels=None):
    tf = exrio.read_table(small_table_path)
    text = raw if raw is not None else json.dumps(doc)
    chans = channels if channels is not None else tf.channels
    return _write_raw(tmp_path / "edited.exr", {schema.JSON_ATTRIBUTE: text}, chans)


def test_refuses_unknown_format_version(small_table_path, tmp_path):
    doc = _doc_of(small_table_path)
    doc["format_version"] = 3
    with pytest.raises(FormatVersionError, match="version 3, but this fibertab reads versions 1 to 2 only; upgrade"):
        exrio.read_table(_rewrite(small_table_path, tmp_path, doc))


def test_refuses_axes_that_do_not_match_the_pixels(small_table_path, tmp_path):
    doc = _doc_of(small_table_path)
    doc["axes"][0]["samples"] = doc["axes"][0]["samples"][:-1]
    doc["axes"][0]["count"] -= 1
    with pytest.raises(CorruptFileError, match="width x height does not match"):
        exrio.read_table(_rewrite(small_table_path, tmp_path, doc))


def test_refuses_layout_that_does_not_match_the_image(small_table_path, tmp_path):
    doc = _doc_of(small_table_path)
    tf = exrio.read_table(small_table_path)
    half = {k: np.ascontiguousarray(v[: v.shape[0] // 2]) for k, v in tf.channels.items()}
    with pytest.raises(CorruptFileError, match="pixels but its axes describe"):
        exrio.read_table(_rewrite(small_table_path, tmp_path, doc, channels=half))


def test_refuses_invalid_and_hostile_json(small_table_path, tmp_path):
    with pytest.raises(CorruptFileError, match="not valid JSON"):
        exrio.read_table(_rewrite(small_table_path, tmp_path, raw="{not json"))
    with pytest.raises(CorruptFileError, match="nests deeper"):
        exrio.read_table(_rewrite(small_table_path, tmp_path, raw="[" * 100000 + "]" * 100000))
    doc = _doc_of(small_table_path)
    doc["axes"][0]["count"] = 10**12
    with pytest.raises(CorruptFileError, match="count does not match"):
        exrio.read_table(_rewrite(small_table_path, tmp_path, doc))


def test_refuses_truncated_file(small_table_path, tmp_path):
    data = small_table_path.read_bytes()
    p = tmp_path / "cut.exr"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptFileError):
        exrio.read_table(p)


def test_no_overwrite_without_force(small_tab, tmp_path):
    p = tmp_path / "t.exr"
    p.write_bytes(b"precious")
    with pytest.raises(TableFileError, match="exists") as info:
        exrio.write_table(p, small_tab)
    # the library's words, not the command line's: a Python caller has no --force
    assert str(info.value).endswith("exists; pass overwrite=True to replace it") and "--force" not in str(info.value)
    assert p.read_bytes() == b"precious"
    exrio.write_table(p, small_tab, overwrite=True)
    assert exrio.read_table(p).meta["model"]["name"] == "hast2006"


def test_missing_output_folder(small_tab, tmp_path):
    with pytest.raises(TableFileError, match="folder .* does not exist"):
        exrio.write_table(tmp_path / "no" / "such" / "t.exr", small_tab)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_interrupted_write_leaves_nothing(small_tab, tmp_path, monkeypatch, exc):
    """An interrupt (or an error) between two blocks of rows: the partial file goes."""
    import contextlib

    real_stream = exrio.stream_table

    @contextlib.contextmanager
    def interrupted(*args, **kwargs):
        with real_stream(*args, **kwargs) as write:
            blocks = []

            def write_then_stop(channels):
                write(channels)
                blocks.append(1)
                if len(blocks) == 2:  # a partial file under the temporary name
                    raise exc("interrupted")

            yield write_then_stop

    monkeypatch.setattr(exrio, "stream_table", interrupted)
    monkeypatch.setattr(exrio, "WRITE_BLOCK_PIXELS", 64)
    target = tmp_path / "t.exr"
    with pytest.raises((KeyboardInterrupt, RuntimeError)):
        exrio.write_table(target, small_tab)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # the temporary file is gone too


def test_written_files_get_the_usual_permissions(small_tab, tmp_path):
    import os

    umask = os.umask(0)
    os.umask(umask)
    p = exrio.write_table(tmp_path / "t.exr", small_tab)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask


def test_openexr_reports_are_kept_off_stdout_and_stderr(capfd):
    """exrio.quiet_fds: what OpenEXR prints while a call fails becomes the refusal's reason and
    reaches neither stdout nor stderr; another writer's output during a call that succeeds does."""
    import os

    with exrio.quiet_fds() as said:
        os.write(1, b"other output\n")
        os.write(2, b"Warning: Exception raised reading pixel data for part 0\n")
    assert said == ["Warning: Exception raised reading pixel data for part 0"]
    out, err = capfd.readouterr()
    assert out == "other output\n" and err == ""
    with pytest.raises(RuntimeError), exrio.quiet_fds() as said:
        os.write(2, b"x.exr: (EXR_ERR_BAD_CHUNK_LEADER) corrupt leader\n")
        raise RuntimeError("failed")
    assert said == ["x.exr: (EXR_ERR_BAD_CHUNK_LEADER) corrupt leader"]
    assert capfd.readouterr() == ("", "")
