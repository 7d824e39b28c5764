"""The paper's pipeline walked step by step from Python: partition, BSP
order, per-box base planes, over compositing, warp."""

import itertools

import numpy as np
import pytest

import spsw
from conftest import SIZE, blob_array

VIEWS = [spsw.Camera.orbit(30, 20), spsw.Camera.orbit(160, -40),
         spsw.Camera.orbit(250, 60, fov=40), spsw.Camera.orbit(-70, 5, fov=25)]


@pytest.mark.parametrize("n", [1, 2, 3, 5, 7, 8, 12])
def test_partition_tiles_the_volume(n):
    dims = (56, 48, 40)                          # (x, y, z)
    p = spsw.partition(dims, n)
    assert len(p) == n and p.domain == dims
    count = np.zeros((40, 48, 56), dtype=np.int32)     # numpy (z, y, x)
    for i, b in enumerate(p):
        assert b.index == i and b.size > 0
        count[b.slices] += 1
        g = b.ghost
        assert spsw.box_ghost(b, dims) == g
        for a in range(3):                       # the ghost range contains the box
            assert g.lo[a] == max(b.lo[a] - 1, 0)
            assert g.hi[a] >= b.hi[a]
    assert count.min() == 1 and count.max() == 1       # no gap, no overlap
    sizes = [b.size for b in p]
    assert max(sizes) <= 1.35 * min(sizes) + 1         # balanced
    nodes = p.nodes
    assert len(nodes) == 2 * n - 1 and nodes[0].parent == -1
    assert sorted(k.box for k in nodes if k.child[0] == -1) == list(range(n))


def test_partition_of_volume_and_array_agree():
    a = blob_array()
    vol = spsw.Volume(a)
    p1, p2, p3 = spsw.partition(vol, 6), spsw.partition(a, 6), spsw.partition(vol.dims, 6)
    assert p1.domain == p2.domain == p3.domain == (56, 48, 40)
    assert p1.boxes == p2.boxes == p3.boxes


def documented_ghost(b, dims):
    """spsw.h: the voxels a box needs are [lo-1, hi+1] clipped (inclusive),
    i.e. half-open [lo-1, hi+2) clipped: [lo, hi] for interpolation and one
    more on each side for central-difference gradients."""
    return spsw.Box(tuple(max(l - 1, 0) for l in b.lo),
                    tuple(min(h + 2, d) for h, d in zip(b.hi, dims)))


def test_ghost_range_is_the_documented_one():
    dims = (56, 48, 40)
    for b in spsw.partition(dims, 6):
        assert b.ghost == documented_ghost(b, dims), (b, b.ghost)


@pytest.mark.parametrize("n", [2, 3, 6, 8])
def test_bsp_order_is_a_view_dependent_permutation(n):
    vol = spsw.Volume(blob_array())
    p = spsw.partition(vol, n)
    orders = set()
    for cam in VIEWS:
        f = spsw.Factor(vol, cam, SIZE)
        order = spsw.bsp_order(p, f)
        assert sorted(order) == list(range(n))
        orders.add(tuple(order))
        # siblings are adjacent: every internal node's boxes form a run of the order
        pos = {b: i for i, b in enumerate(order)}
        for k in p.nodes:
            run = sorted(pos[b] for b in range(k.first, k.first + k.count))
            assert run == list(range(run[0], run[0] + k.count))
        for i, k in enumerate(p.nodes):
            if k.child[0] != -1:
                front = p.front_child(i, f)
                assert front in (0, 1)
                # the front child's boxes come first in the order
                fc = p.nodes[k.child[front]]
                assert pos[fc.first] < pos[p.nodes[k.child[1 - front]].first]
    assert len(orders) > 1, "the order does not depend on the view"


def test_bsp_front_box_is_nearer_the_eye():
    vol = spsw.Volume(blob_array())
    p = spsw.partition(vol, 2)
    axis = next(k.axis for k in p.nodes if k.child[0] != -1)
    # look along the split axis from either side: the front box flips
    firsts = set()
    for sign in (-1, 1):
        eye = [0.0, 0.0, 0.0]
        eye[axis] = sign * 300.0
        up = (0, 0, 1) if axis != 2 else (0, 1, 0)
        f = spsw.Factor(vol, spsw.Camera.look_at(eye, up=up, fov=30), SIZE)
        front = spsw.bsp_order(p, f)[0]
        firsts.add(front)
        centre = (p[front].lo[axis] + p[front].hi[axis]) / 2.0 - (vol.dims[axis] - 1) / 2.0
        assert centre * sign > 0, "front box is on the far side"
    assert firsts == {0, 1}


@pytest.mark.parametrize("n,cam", list(itertools.product([2, 3, 5, 8], VIEWS[:3])))
def test_composite_of_box_images_equals_render_parts(n, cam):
    vol = spsw.Volume(blob_array())
    bg = (0.1, 0.0, 0.2, 1.0)
    ref = spsw.render(vol, cam, size=SIZE, parts=n, background=bg)
    f = spsw.Factor(vol, cam, SIZE)
    p = spsw.partition(vol, n)
    with spsw.Renderer() as r:
        planes = [r.render_box(vol, f, b) for b in p]
    for b, pl in zip(p, planes):
        assert pl.rect == f.footprint(b)
        assert pl.rgba.dtype == np.float32 and pl.rgba.shape == (pl.h, pl.w, 4)
    # spsw_composite_tree, what render(parts=N) does: the same pixels
    tree = spsw.composite_tree(p, f, planes)
    assert np.array_equal(spsw.warp(f, tree, bg), ref)
    # front to back in BSP order with the over operator, from Python
    order = spsw.bsp_order(p, f)
    acc = planes[order[0]]
    for i in order[1:]:
        acc = spsw.composite_over(acc, planes[i])
    assert acc.rect == tree.rect
    assert np.allclose(acc.rgba, tree.rgba, atol=1e-5)
    img = spsw.warp(f, acc, bg)
    assert np.abs(img.astype(int) - ref.astype(int)).max() <= 1
    # and the partition invariance itself: N boxes look like one
    one = spsw.render(vol, cam, size=SIZE, parts=1, background=bg)
    assert np.abs(one.astype(int) - ref.astype(int)).max() <= 1


def test_wrong_order_is_visible():
    """Compositing back to front gives a different image (the order matters)."""
    vol = spsw.Volume(blob_array())
    cam = VIEWS[0]
    f = spsw.Factor(vol, cam, SIZE)
    p = spsw.partition(vol, 4)
    with spsw.Renderer() as r:
        planes = [r.render_box(vol, f, b) for b in p]
    order = spsw.bsp_order(p, f)
    fwd, rev = planes[order[0]], planes[order[-1]]
    for i in order[1:]:
        fwd = spsw.composite_over(fwd, planes[i])
    for i in reversed(order[:-1]):
        rev = spsw.composite_over(rev, planes[i])
    assert np.abs(fwd.rgba - rev.rgba).max() > 0.05


def test_node_renders_its_block_with_ghosts_only():
    """A render node holds only its ghost range (offset + domain): its base
    plane equals the one rendered from the whole volume."""
    a = blob_array()
    whole = spsw.Volume(a)
    p = spsw.partition(whole, 4)
    f = spsw.Factor(whole, VIEWS[2], SIZE)
    with spsw.Renderer() as r:
        for b in p:
            g = documented_ghost(b, whole.dims)
            block = a[g.slices]
            local = spsw.Volume(block, offset=g.lo, domain=whole.dims)
            assert local.offset == g.lo and local.domain == whole.dims
            assert not local.copied            # a view of the big array
            mine = r.render_box(local, f, b)
            ref = r.render_box(whole, f, b)
            assert mine.rect == ref.rect
            assert np.array_equal(mine.rgba, ref.rgba)
        # without the ghost voxels the core refuses
        b = p[0]
        local = spsw.Volume(a[b.slices], offset=b.lo, domain=whole.dims)
        with pytest.raises(spsw.Error) as e:
            r.render_box(local, f, b)
        assert e.value.name == "SPSW_ERANGE"


def test_composite_over_formula():
    rng = np.random.default_rng(5)

    def premult(h, w):
        a = rng.random((h, w, 1)).astype(np.float32)
        c = rng.random((h, w, 3)).astype(np.float32) * a
        return np.concatenate([c, a], axis=2)
    front = spsw.Plane(premult(6, 5), x=2, y=1)
    back = spsw.Plane(premult(4, 7), x=4, y=3)
    out = spsw.composite_over(front, back)
    assert out.rect == (2, 1, 9, 6)
    F = np.zeros((6, 9, 4), np.float32)
    B = np.zeros((6, 9, 4), np.float32)
    F[0:6, 0:5] = front.rgba
    B[2:6, 2:9] = back.rgba
    expect = F + (1 - F[..., 3:4]) * B
    assert np.allclose(out.rgba, expect, atol=1e-6)
    # plain arrays (offset 0) and (array, (x, y)) tuples are accepted, and a
    # strided (non-contiguous) input is copied, not misread
    big = np.zeros((6, 10, 4), np.float32)
    big[:, ::2] = front.rgba
    out2 = spsw.composite_over((big[:, ::2], (2, 1)), back)
    assert np.array_equal(out2.rgba, out.rgba)
    assert np.allclose(spsw.composite_over(F, B).rgba, expect, atol=1e-6)
    # empty partial images (a box whose footprint is empty) compose as nothing
    empty = spsw.Plane.empty(0, 0, 0, 0)
    assert spsw.composite_over(empty, empty).rect == (0, 0, 0, 0)
    alone = spsw.composite_over(empty, front)
    assert alone.rect == front.rect and np.array_equal(alone.rgba, front.rgba)
    thin = spsw.composite_over(spsw.Plane(front.rgba[:1], 2, 1), spsw.Plane(back.rgba[:, :1], 4, 3))
    assert thin.rect == (2, 1, 5, 6)


def test_raycast_pipeline_matches_render():
    vol = spsw.Volume(blob_array())
    cam = VIEWS[1]
    n = 3
    ref = spsw.render(vol, cam, size=SIZE, parts=n, method="raycast")
    f = spsw.Factor(vol, cam, SIZE)
    p = spsw.partition(vol, n)
    with spsw.Renderer() as r:
        planes = [r.raycast_box(vol, f, b) for b in p]
    tree = spsw.composite_tree(p, f, planes)
    screen = spsw.Plane.empty(0, 0, SIZE[0], SIZE[1])
    full = spsw.composite_over(tree, screen)
    assert np.array_equal(spsw.plane_to_image(full, SIZE), ref)


def test_factor_attributes():
    vol = spsw.Volume(blob_array(), spacing=(1, 1, 2))
    f = spsw.Factor(vol, spsw.Camera.orbit(10, 80), (100, 90))
    assert f.axis == 2                          # looking almost straight down z
    assert f.domain == (56, 48, 40) and f.spacing == (1.0, 1.0, 2.0)
    assert f.size == (100, 90) and f.base_size[0] > 0 and f.base_size[1] > 0
    assert f.warp_matrix.shape == (3, 3) and not f.perspective
    s, tu, tv = f.slice(0)
    assert s == 1.0
    with pytest.raises(ValueError):
        f.slice(40)
    pf = spsw.Factor(vol, spsw.Camera.orbit(10, 80, fov=30), (100, 90))
    assert pf.perspective
