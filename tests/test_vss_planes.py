"""lp.vss.planes (interpretation planes, seed 000 §2.2) and lp.vss.segments (the segments CSV)."""
from pathlib import Path

import numpy as np
import pytest

from stats import chi2_band

from lp.camera import Camera, Intrinsics, Pose
from lp.errors import InputError
from lp.vss.planes import interpretation_plane, plane_from_points, planes_from_segments
from lp.vss.segments import Segment, check_edges, read_segments, write_segments

DATA = Path(__file__).parent / "data" / "vss_segments"

#: an edge 2 m long about 4 m in front of the camera (mm)
P1 = np.array([400.0, -300.0, 150.0])
P2 = np.array([-900.0, 700.0, 1400.0])


def make_camera(distorted: bool = True) -> Camera:
    """A 640 × 480 camera with skew and Brown–Conrady distortion, looking at the edge from 4 m."""
    dist = dict(skew=0.7, k1=-0.12, k2=0.03, k3=0.0, p1=4e-4, p2=-3e-4) if distorted else {}
    intr = Intrinsics(fx=800.0, fy=790.0, cx=322.0, cy=236.0, width=640, height=480, **dist)
    return Camera(intr, Pose.look_at((2500.0, -3000.0, 1800.0), (0.0, 0.0, 600.0)), name="left")


@pytest.mark.parametrize("distorted", [False, True])
def test_plane_contains_the_true_edge_and_its_centre(distorted):
    cam = make_camera(distorted)
    q1, q2 = cam.project(P1), cam.project(P2)
    pl = interpretation_plane(cam, q1, q2, 0.5, edge=4)
    assert pl.edge == 4 and pl.camera == "left"
    assert abs(np.linalg.norm(pl.normal) - 1.0) < 1e-15
    np.testing.assert_array_equal(pl.point, cam.pose.C_world)
    # the true edge (and points beyond its ends on its line) lie in the plane; the offset is n · C
    for p in (P1, P2, P1 + 2.5 * (P2 - P1), P1 - 0.7 * (P2 - P1)):
        assert abs(pl.distance(p)) < 1e-9 * np.linalg.norm(p - cam.pose.C_world)
    assert abs(pl.distance(cam.pose.C_world)) < 1e-9
    # a point 1 mm off the plane is 1 mm away: the normal is the plane's, not some other vector
    assert abs(pl.distance(P1 + pl.normal) - 1.0) < 1e-9
    # the normal is oriented along r1 × r2 (world rays)
    _, d = cam.ray(np.vstack([q1, q2]))
    assert pl.normal @ np.cross(d[0], d[1]) > 0


def test_several_endpoints_of_one_edge_give_its_plane():
    cam = make_camera()
    pts = [P1 + t * (P2 - P1) for t in (0.0, 0.3, 0.55, 1.0)]
    pl = plane_from_points(cam, cam.project(np.array(pts)), 1.0, edge=2)
    for p in pts:
        assert abs(pl.distance(p)) < 1e-9 * 5000
    # the same plane (same orientation) as the two-endpoint plane of the edge
    two = interpretation_plane(cam, cam.project(P1), cam.project(P2), 1.0)
    assert np.linalg.norm(pl.normal - two.normal) < 1e-12


def _plane_vector(cam, q, k=2):
    pl = plane_from_points(cam, q.reshape(k, 2), 1.0)
    return np.r_[pl.normal, pl.offset]


@pytest.mark.parametrize("k", [2, 4])
def test_jacobian_matches_central_differences(k):
    cam = make_camera()
    pts = np.array([P1 + t * (P2 - P1) for t in np.linspace(0.0, 1.0, k)])
    q = cam.project(pts) + np.array([[0.3, -0.2], [-0.1, 0.4], [0.2, 0.1], [-0.3, -0.3]])[:k]
    pl = plane_from_points(cam, q, 1.0)
    h = 1e-4
    num = np.zeros((4, 2 * k))
    for j in range(2 * k):
        dq = np.zeros(2 * k)
        dq[j] = h
        num[:, j] = (_plane_vector(cam, q.reshape(-1) + dq, k) - _plane_vector(cam, q.reshape(-1) - dq, k)) / (2 * h)
    scale = np.abs(num).max(axis=1, keepdims=True)
    # central differences of step h err by O(h²) · third derivative: 1e-7 of each row's scale
    assert np.abs(pl.jacobian - num).max() < 1e-6 * scale.max()
    np.testing.assert_allclose(pl.jacobian / scale, num / scale, atol=1e-6)


def test_covariance_has_rank_two_with_the_constraint_directions_as_null_space():
    cam = make_camera()
    pl = interpretation_plane(cam, cam.project(P1), cam.project(P2), [[[1.0, 0.3], [0.3, 2.0]], [[0.5, 0.0], [0.0, 0.5]]])
    # rank 2, with d rescaled to the normal's units (d ~ |C| n)
    D = np.diag([1.0, 1.0, 1.0, 1.0 / np.linalg.norm(pl.point)])
    w = np.linalg.eigvalsh(D @ pl.cov @ D)
    assert w[1] < 1e-12 * w[-1] and w[2] > 1e-3 * w[-1], w
    wn = np.linalg.eigvalsh(pl.cov_normal)
    assert wn[0] < 1e-12 * wn[-1] and wn[1] > 1e-3 * wn[-1], wn
    # n stays unit: (n, 0) is a null vector; the plane keeps passing through C: (C, −1) is one
    for v in (np.r_[pl.normal, 0.0], np.r_[pl.point, -1.0] / np.linalg.norm(np.r_[pl.point, -1.0])):
        assert v @ pl.cov @ v < 1e-12 * w[-1]
    # scaling σ by 2 scales the covariance by 4
    pl2 = interpretation_plane(cam, cam.project(P1), cam.project(P2), 2.0)
    pl1 = interpretation_plane(cam, cam.project(P1), cam.project(P2), 1.0)
    np.testing.assert_allclose(pl2.cov, 4 * pl1.cov, rtol=1e-12, atol=1e-30)


def test_covariance_matches_a_monte_carlo_scatter_of_the_normal():
    """The scatter of n over 4000 noisy segments (σ = 1 px) along the two free directions against the
    predicted variances: (N − 1) s² / λ ~ χ²(N − 1), band at α = 1e-6 each (two assertions, ledger in
    docs/testing.md). The linearisation is good to (σ / segment length)² ≈ 1e-5, far inside the band."""
    cam = make_camera()
    q0 = np.vstack([cam.project(P1), cam.project(P2)])
    sigma = 1.0
    pl = plane_from_points(cam, q0, sigma)
    lam, E = np.linalg.eigh(pl.cov_normal)
    lam, E = lam[1:], E[:, 1:]  # the two free directions (the third is n itself, variance 0)
    rng = np.random.default_rng(18_002)
    N = 4000
    z = np.empty((N, 2))
    for i in range(N):
        n = plane_from_points(cam, q0 + rng.normal(0.0, sigma, q0.shape), sigma).normal
        z[i] = (n - pl.normal) @ E
    lo, hi = chi2_band(N - 1, 1e-6)
    for j in range(2):
        stat = (N - 1) * z[:, j].var(ddof=1) / lam[j]
        assert lo < stat < hi, (j, stat, lo, hi)
    # the two components are uncorrelated, as predicted (eigen-directions): |r| < 6 / √N
    assert abs(np.corrcoef(z.T)[0, 1]) < 6 / np.sqrt(N)


def test_degenerate_input_is_an_input_error():
    cam = make_camera()
    q = cam.project(P1)
    with pytest.raises(InputError, match="edge 3: the endpoints coincide"):
        interpretation_plane(cam, q, q + 1e-9, 1.0, edge=3)
    with pytest.raises(InputError, match="not finite"):
        interpretation_plane(cam, q, (np.nan, 3.0), 1.0)
    with pytest.raises(InputError, match="two coordinates"):
        interpretation_plane(cam, q, (1.0, 2.0, 3.0), 1.0)
    with pytest.raises(InputError, match="sigma_px"):
        interpretation_plane(cam, q, q + 10, -1.0)
    with pytest.raises(InputError, match="at least two endpoints"):
        plane_from_points(cam, q.reshape(1, 2), 1.0)
    # a pixel far beyond the fold of strong barrel distortion cannot be undistorted
    intr = Intrinsics(fx=100.0, fy=100.0, cx=0.0, cy=0.0, k1=-0.5)
    bad = Camera(intr, cam.pose, "fisheye")
    with pytest.raises(InputError, match="cannot be undistorted"):
        interpretation_plane(bad, (0.0, 0.0), (5000.0, 0.0), 1.0)
    # rays along one line through the centre (several endpoints, all the same pixel up to 1e-12)
    with pytest.raises(InputError, match="coincide"):
        plane_from_points(cam, np.vstack([q, q, q + 1e-12]), 1.0)


def test_planes_from_segments_combines_the_segments_of_an_edge():
    cam = make_camera()
    a, b, c = (P1 + t * (P2 - P1) for t in (0.0, 0.4, 0.6))
    segs = [Segment(4, cam.project(a), cam.project(b), 0.5), Segment(1, cam.project(P1), cam.project(P1 + [0, 0, 500.0])),
            Segment(4, cam.project(c), cam.project(P2), 2.0)]
    planes = planes_from_segments(cam, segs, 1.0)
    assert [p.edge for p in planes] == [4, 1]
    assert planes[0].q.shape == (4, 2)
    for p in (a, b, c, P2):
        assert abs(planes[0].distance(p)) < 1e-9 * 5000
    # the per-segment σ is used: the combined plane is tighter than the σ = 2 segment alone, looser
    # than if every endpoint had σ = 0.5
    alone = interpretation_plane(cam, cam.project(c), cam.project(P2), 2.0)
    tight = plane_from_points(cam, planes[0].q, 0.5)
    tr = np.trace(planes[0].cov_normal)
    assert np.trace(tight.cov_normal) < tr < np.trace(alone.cov_normal)
    separate = planes_from_segments(cam, segs, 1.0, combine=False)
    assert [p.edge for p in separate] == [4, 1, 4]


# ---------------------------------------------------------------------------------------------
# the segments file
# ---------------------------------------------------------------------------------------------


def test_read_segments_of_a_good_file():
    segs = read_segments(DATA / "good.csv")
    assert [s.edge for s in segs] == [5, 4, 4]
    np.testing.assert_array_equal(segs[0].q1, [101.25, 340.5])
    np.testing.assert_array_equal(segs[0].q2, [388.0, 301.75])
    assert segs[0].sigma is None
    assert segs[2].where.endswith("good.csv: line 6")
    s2 = read_segments(DATA / "with_sigma.csv")
    assert [s.sigma for s in s2] == [0.5, 1.5] and s2[1].length_px == 10.0


def test_write_then_read_is_exact(tmp_path):
    rng = np.random.default_rng(3)
    segs = [Segment(int(e), rng.uniform(0, 512, 2), rng.uniform(0, 512, 2)) for e in (3, 1, 3, 12)]
    p = tmp_path / "s.csv"
    write_segments(p, segs)
    back = read_segments(p)
    assert [s.edge for s in back] == [3, 1, 3, 12]
    for s, t in zip(segs, back):
        np.testing.assert_array_equal(s.q1, t.q1)
        np.testing.assert_array_equal(s.q2, t.q2)
    write_segments(p, [Segment(2, (0.0, 0.0), (1.0, 1.0), 0.25)])
    assert read_segments(p)[0].sigma == 0.25
    with pytest.raises(ValueError):
        write_segments(p, [Segment(2, (0, 0), (1, 1), 0.25), Segment(2, (0, 0), (1, 1))])


@pytest.mark.parametrize("name, message", [
    ("no_header.csv", "bad/no_header.csv: line 1: not a CSV observation file"),
    ("missing_column.csv", "bad/missing_column.csv: line 1: missing column 'v2'"),
    ("non_numeric.csv", "bad/non_numeric.csv: line 3, column 'v1': 'abc' is not a number"),
    ("non_finite.csv", "bad/non_finite.csv: line 2, column 'u2': 'inf' is not a finite number"),
    ("edge_zero.csv", "bad/edge_zero.csv: line 3, column 'edge': 0 is not an edge number (an integer >= 1)"),
    ("edge_fraction.csv", "bad/edge_fraction.csv: line 2, column 'edge': 2.5 is not an edge number"),
    ("zero_length.csv", "bad/zero_length.csv: line 3: the segment has zero length"),
    ("empty.csv", "bad/empty.csv: empty file; expected a header line edge,u1,v1,u2,v2"),
    ("header_only.csv", "bad/header_only.csv: no data rows"),
    ("bad_sigma.csv", "bad/bad_sigma.csv: line 2, column 'sigma': 0 is not a positive"),
    ("short_row.csv", "bad/short_row.csv: line 2: 4 fields, expected 5"),
    ("unknown_column.csv", "bad/unknown_column.csv: line 1: unknown column 'colour'"),
])
def test_bad_segment_files_name_the_file_line_and_problem(name, message, tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / name).write_bytes((DATA / name).read_bytes())
    with pytest.raises(InputError) as exc:
        read_segments(bad / name)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(str(tmp_path)) and message in msg, msg


def test_not_a_regular_file_and_missing_file():
    with pytest.raises(InputError, match="is a directory"):
        read_segments(DATA)
    with pytest.raises(InputError, match="file not found"):
        read_segments(DATA / "nonexistent.csv")


def test_check_edges_names_the_line():
    segs = read_segments(DATA / "good.csv")
    check_edges(segs, 7)
    with pytest.raises(InputError, match=r"good.csv: line 3: edge 5 is not an edge of the model \(it has 4 edges\)"):
        check_edges(segs, 4)
