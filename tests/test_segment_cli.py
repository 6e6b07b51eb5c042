"""Reading a user's clouds (``multibody.pointclouds``) and ``python -m multibody.segment``."""

import json

import numpy as np
import open3d as o3d
import pytest

from multibody.export import export
from multibody.pointclouds import read_points
from multibody.segment import main
from tests.helpers import run_without_hydra


def cloud(n: int, seed: int) -> np.ndarray:
    return (0.3 * np.random.default_rng(seed).standard_normal((n, 3))).astype(np.float32)


def write_cloud(path, points):
    if path.suffix == ".npy":
        np.save(path, points)
    else:
        pcd = o3d.geometry.PointCloud()
        pcd.points = o3d.utility.Vector3dVector(points.astype(np.float64))
        assert o3d.io.write_point_cloud(str(path), pcd)
    return path


@pytest.mark.parametrize("suffix", [".npy", ".ply", ".pcd"])
def test_read_points_round_trips(tmp_path, suffix):
    points = cloud(40, 0)
    read = read_points(write_cloud(tmp_path / f"a{suffix}", points))
    assert read.dtype == np.float32 and read.shape == (40, 3)
    np.testing.assert_allclose(read, points, atol=1e-6)


def test_bad_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.ply"):
        read_points(tmp_path / "missing.ply")
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    with pytest.raises(ValueError, match=r"a.obj: unknown point-cloud suffix"):
        read_points(tmp_path / "a.obj")
    np.save(tmp_path / "flat.npy", np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"flat.npy: a .npy point cloud must be a numeric"):
        read_points(tmp_path / "flat.npy")
    bad = cloud(6, 1)
    bad[4, 2] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    with pytest.raises(ValueError, match=r"nan.npy: 1 point\(s\) with NaN .*row 4"):
        read_points(tmp_path / "nan.npy")
    mesh = o3d.geometry.TriangleMesh.create_box()
    mesh_only = tmp_path / "mesh.ply"
    assert o3d.io.write_triangle_mesh(str(mesh_only), mesh)
    with pytest.raises(ValueError, match=r"mesh.ply: holds a mesh \(12 triangles\)"):
        read_points(mesh_only)
    (tmp_path / "empty.xyz").write_text("")
    with pytest.raises(ValueError, match="empty.xyz: holds no points"):
        read_points(tmp_path / "empty.xyz")


def test_cli_writes_coloured_parts(tiny_run, tmp_path, capsys):  # noqa: F811
    model = export(tiny_run, tmp_path / "model.pt")
    pc1, pc2 = cloud(700, 2), cloud(650, 3)
    a = write_cloud(tmp_path / "a.ply", pc1)
    b = write_cloud(tmp_path / "b.npy", pc2)
    out = tmp_path / "out" / "parts.ply"
    main([str(a), str(b), "--out", str(out), "--model", str(model)])
    assert "frame 1:" in capsys.readouterr().out
    written = o3d.io.read_point_cloud(str(out))
    assert len(written.points) == 700 and written.has_colors()
    frame2 = o3d.io.read_point_cloud(str(out.with_name("parts.frame2.ply")))
    assert len(frame2.points) == 650
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["sampled_points"] == 512 and summary["points"] == [700, 650]
    assert sum(p["points"] for p in summary["parts"]) == 700
    arrays = np.load(out.with_suffix(".npz"))
    assert arrays["labels1"].shape == (700,) and arrays["flow"].shape == (700, 3)
    colours = np.asarray(written.colors)
    for part in np.unique(arrays["labels1"]):  # one colour per part
        assert len(np.unique(colours[arrays["labels1"] == part].round(3), axis=0)) == 1


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([str(tmp_path / "none.ply"), str(tmp_path / "none.ply"), "--out", "x.ply"])
    assert exit_info.value.code == 2
    assert "none.ply: no such point-cloud file" in capsys.readouterr().err


def test_the_shipped_model_segments_without_hydra_omegaconf_or_lightning(tmp_path):
    """``load("pretrained")`` on a fresh clone: the package's file, a few MB, no config files
    and no Hydra, OmegaConf or Lightning (their imports are made to fail)."""
    from multibody.api import PRETRAINED

    assert PRETRAINED.is_file() and PRETRAINED.stat().st_size < 5e6
    script = (
        "import numpy as np, multibody\n"
        "pc = np.random.default_rng(0).standard_normal((700, 3)).astype('float32')\n"
        "out = multibody.load('pretrained').segment(pc, pc + 0.01, flow=np.full_like(pc, 0.01))\n"
        "print(out['part_labels1'].shape, out['sample1'].shape)\n"
    )
    assert run_without_hydra(script, tmp_path) == "(700,) (512,)"


def test_cli_names_a_bad_flow_file(tiny_run, tmp_path, capsys):  # noqa: F811
    a = write_cloud(tmp_path / "a.npy", cloud(40, 4))
    flow = cloud(40, 5)
    flow[7] = np.inf
    np.save(tmp_path / "flow.npy", flow)
    with pytest.raises(SystemExit):
        main([str(a), str(a), "--out", str(tmp_path / "p.ply"), "--model", str(tiny_run),
              "--flow", str(tmp_path / "flow.npy")])
    assert "flow.npy: 1 point(s) with NaN or inf coordinates (first at row 7)" in (
        capsys.readouterr().err)
    np.save(tmp_path / "short.npy", cloud(30, 6))
    with pytest.raises(SystemExit):
        main([str(a), str(a), "--out", str(tmp_path / "p.ply"), "--model", str(tiny_run),
              "--flow", str(tmp_path / "short.npy")])
    assert "short.npy: the flow must be (N, 3) = (40, 3)" in capsys.readouterr().err
