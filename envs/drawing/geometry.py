"""Signed distance to a polygon and contour coverage, for many points at once (pure numpy).

The signed distance ``D(C, A)`` of Nataraj and Pai is ``> 0`` inside the contour, ``< 0`` outside and
``0`` on an edge; its magnitude is the distance to the nearest edge. It equals
``cv2.pointPolygonTest(contour, (x, y), measureDist=True)`` but is computed for all agents in
one pass: point-to-segment distances over every (agent, edge) pair, and an even-odd crossing
test for the sign. Even-odd over the edges of all rings treats holes as outside, so the same
code serves polygons with and without holes. With 20 agents and ~100 edges this costs about
as much as 20 calls of ``pointPolygonTest`` and also yields the nearest contour point, which
the observations need and OpenCV does not return.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sb3_maddpg.envs.drawing.digits import Polygon


@dataclass(frozen=True)
class Segments:
    """The edges of a polygon's rings, as flat ``(m,)`` arrays (points are complex numbers ``x + iy``).

    Edge ``e`` runs from ``start[e]`` to ``start[e] + vector[e]``; zero-length edges are dropped.
    """

    start: np.ndarray
    vector: np.ndarray
    total_length: float
    #: ``conj(vector) / |vector|^2``, so that ``real((p - start) * projector)`` is the projection parameter
    projector: np.ndarray
    length: np.ndarray
    #: y of both ends and ``dx / dy`` (0 for horizontal edges, which never cross), for the crossing test
    start_y: np.ndarray
    end_y: np.ndarray
    slope: np.ndarray

    @classmethod
    def of(cls, polygon: Polygon) -> Segments:
        starts, ends = [], []
        for ring in polygon.rings:
            z = _to_complex(np.asarray(ring, dtype=np.float64))
            starts.append(z)
            ends.append(np.roll(z, -1))
        a, b = np.concatenate(starts), np.concatenate(ends)
        keep = a != b
        a, b = a[keep], b[keep]
        d = b - a
        len2 = d.real**2 + d.imag**2
        horizontal = d.imag == 0
        slope = np.where(horizontal, 0.0, d.real / np.where(horizontal, 1.0, d.imag))
        return cls(
            start=a,
            vector=d,
            total_length=float(np.sqrt(len2).sum()),
            projector=np.conj(d) / len2,
            length=np.sqrt(len2),
            start_y=a.imag.copy(),
            end_y=b.imag.copy(),
            slope=slope,
        )


@dataclass(frozen=True)
class ContourQuery:
    """Everything known about some points relative to a contour, computed once per step.

    :param signed_distance: ``D`` per point, ``(n,)``: > 0 inside, < 0 outside, 0 on an edge
    :param nearest: the nearest contour point of each point, ``(n, 2)``
    :param edge_distance: distance of every point to every edge, ``(n, m)``
    :param offset: every point minus every edge start, complex ``(n, m)``
    """

    signed_distance: np.ndarray
    nearest: np.ndarray
    edge_distance: np.ndarray
    offset: np.ndarray


def _to_complex(points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` float64 points as ``(n,)`` complex ``x + iy`` (a view when the array is contiguous)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    return points.view(np.complex128)[:, 0]


def query_contour(segments: Segments, points: np.ndarray) -> ContourQuery:
    """Signed distances, nearest contour points and the point-edge distances of ``(n, 2)`` points."""
    z = _to_complex(points)
    offset = z[:, None] - segments.start  # (n, m)
    t = (offset * segments.projector).real
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    to_edge = offset - t * segments.vector  # the point minus its projection on the edge
    edge_distance = np.abs(to_edge)
    rows = np.arange(len(z))
    closest = edge_distance.argmin(axis=1)
    dist = edge_distance[rows, closest]
    nearest = z - to_edge[rows, closest]
    # Even-odd rule: count the edges crossed by a ray from the point towards +x.
    y = z.imag[:, None]
    straddles = (segments.start_y > y) != (segments.end_y > y)
    crossings = np.count_nonzero(straddles & (offset.real < offset.imag * segments.slope), axis=1)
    signed = np.where(crossings & 1, dist, -dist)
    signed += 0.0  # turns the -0.0 of points exactly on an edge into 0.0
    return ContourQuery(signed, np.stack([nearest.real, nearest.imag], axis=1), edge_distance, offset)


def signed_distance(segments: Segments, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of each point to the polygon, and the nearest point on its contour.

    :param segments: the polygon's edges (:meth:`Segments.of`)
    :param points: ``(n, 2)`` positions
    :return: ``D`` ``(n,)`` float64 (``> 0`` inside, ``< 0`` outside, ``0`` on an edge) and the
        nearest contour points ``(n, 2)``
    """
    query = query_contour(segments, points)
    return query.signed_distance, query.nearest


def covered_fraction(segments: Segments, points: np.ndarray, radius: float, query: ContourQuery | None = None) -> float:
    """The fraction of the contour's length that lies within ``radius`` of at least one point.

    Exact: each (edge, point) pair within reach gives the interval of the edge inside the point's
    disc. Intervals are placed at ``edge index + [start, end]`` so that one global sort and a
    running maximum of the ends merges the overlaps of every edge at once.

    :param query: the points' :func:`query_contour`, when already computed
    """
    if len(points) == 0 or radius <= 0:
        return 0.0
    if query is None:
        query = query_contour(segments, points)
    point_idx, edge_idx = np.nonzero(query.edge_distance < radius)
    if len(edge_idx) == 0:
        return 0.0
    offset = query.offset[point_idx, edge_idx]
    d = segments.vector[edge_idx]
    len2 = d.real**2 + d.imag**2
    proj = (offset * np.conj(d)).real  # |d|^2 times the parameter of the projection
    disc = proj * proj - len2 * (offset.real**2 + offset.imag**2 - radius * radius)
    root = np.sqrt(np.maximum(disc, 0.0))
    # np.minimum/np.maximum: np.clip's Python overhead is most of its cost on small arrays.
    start = edge_idx + np.maximum((proj - root) / len2, 0.0)
    end = edge_idx + np.minimum((proj + root) / len2, 1.0)
    order = np.argsort(start, kind="stable")
    start, end, edge_idx = start[order], end[order], edge_idx[order]
    reach = np.maximum.accumulate(end)
    reach_before = np.concatenate([[-1.0], reach[:-1]])
    new_part = np.maximum(end - np.maximum(start, reach_before), 0.0)
    return float(np.dot(new_part, segments.length[edge_idx]) / segments.total_length)


def polygon_centroid(polygon: Polygon) -> np.ndarray:
    """The area centroid of the polygon (holes subtracted), ``(2,)`` float64."""
    total_area, moment = 0.0, np.zeros(2)
    for k, ring in enumerate(polygon.rings):
        r = np.asarray(ring, dtype=np.float64)
        x, y = r[:, 0], r[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        signed_area = 0.5 * cross.sum()
        if signed_area == 0:
            continue
        # Rings come in either orientation: weigh by |area|, the outer ring positive and holes negative.
        weight = (1.0 if k == 0 else -1.0) * np.sign(signed_area)
        total_area += weight * signed_area
        moment += weight * np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / 6.0
    if total_area == 0:
        return np.asarray(polygon.outer, dtype=np.float64).mean(axis=0)
    return moment / total_area


def resample_ring(ring: np.ndarray, n_points: int) -> np.ndarray:
    """``n_points`` points equally spaced along a closed ring's length, starting at its first vertex, ``(n, 2)``."""
    r = np.asarray(ring, dtype=np.float64)
    closed = np.concatenate([r, r[:1]])
    cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    targets = np.linspace(0.0, cumulative[-1], n_points, endpoint=False)
    return np.stack([np.interp(targets, cumulative, closed[:, 0]), np.interp(targets, cumulative, closed[:, 1])], 1)
