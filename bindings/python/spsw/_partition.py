"""The kd (= BSP = compositing) tree: :class:`Partition`
(``spsw_partition_t``), :func:`partition` and :func:`bsp_order`."""

from ctypes import byref, c_int

from . import _lib
from ._args import _arr3, _domain_spacing, _int3, _posint
from ._box import _box_from, _box_struct
from ._camera import _factor
from ._handle import _Handle
from ._lib import core


class Partition(_Handle):
    """The kd (= BSP = compositing) tree over n boxes of a domain
    (``spsw_partition_t``); a sequence of its :class:`Box` es (box i has
    ``index`` i).  ``Partition(dims_or_volume, n)``: a Volume (its domain), a
    numpy array (its shape reversed) or dims (x, y, z)."""

    _destroy = core.spsw_partition_destroy

    def __init__(self, dims_or_volume, n):
        domain, _ = _domain_spacing(dims_or_volume)
        n = _posint(n, "n")
        ptr = _lib.PartitionP()
        core.spsw_partition_create(byref(ptr), _arr3(c_int, domain), n, None)
        self._ptr = ptr
        self._load()

    @classmethod
    def from_boxes(cls, domain, boxes):
        """The BSP tree over boxes a caller already has (in situ); they must
        tile the domain and admit guillotine cuts (else Error SPSW_EDECOMP)."""
        domain = _int3(domain, "domain", 2)
        boxes = list(boxes)
        if not boxes:
            raise ValueError("from_boxes needs at least one box")
        arr = (_lib.BoxStruct * len(boxes))(*[_box_struct(b) for b in boxes])
        ptr = _lib.PartitionP()
        err = _lib.errbuf()
        core.spsw_partition_from_boxes(byref(ptr), _arr3(c_int, domain), arr, len(boxes), None,
                                       err, len(err))
        self = cls.__new__(cls)
        self._ptr = ptr
        self._load()
        return self

    def _load(self):
        p = self._ptr
        n = core.spsw_partition_count(p)
        boxes = []
        for i in range(n):
            o, g = _lib.BoxStruct(), _lib.BoxStruct()
            core.spsw_partition_box(p, i, byref(o), byref(g))
            boxes.append(_box_from(o, _box_from(g), i))
        self._boxes = boxes
        d = (c_int * 3)()
        core.spsw_partition_get_domain(p, d)
        self.domain = tuple(d)

    def _domain_and_spacing(self):
        """(domain, spacing 1): a partition stands for its domain."""
        return self.domain, (1.0, 1.0, 1.0)

    @property
    def boxes(self):
        return list(self._boxes)

    def __len__(self):
        return len(self._boxes)

    def __getitem__(self, i):
        return self._boxes[i]

    def __iter__(self):
        return iter(self._boxes)

    @property
    def nodes(self):
        """The kd-tree nodes (``spsw_kdnode_t``), node 0 is the root."""
        p = self._handle()
        out = []
        for i in range(core.spsw_partition_node_count(p)):
            k = _lib.out_struct(_lib.KdNode)
            core.spsw_partition_node(p, i, byref(k))
            out.append(k)
        return out

    def front_child(self, node, factor):
        """Which child (0 or 1) of internal node `node` is in front."""
        return core.spsw_partition_front_child(self._handle(), _posint(node, "node", 0),
                                               byref(_factor(factor).struct))

    def order(self, factor):
        """Front-to-back box order for a view: a list, [0] is the front box."""
        f = _factor(factor)
        if tuple(f.struct.domain) != self.domain:
            raise ValueError("the factor's domain %r differs from the partition's %r"
                             % (tuple(f.struct.domain), self.domain))
        out = (c_int * len(self))()
        core.spsw_partition_order(self._handle(), byref(f.struct), out)
        return list(out)

    def schedule(self, box):
        """Box `box`'s part of the binary-tree compositing
        (``spsw_partition_schedule``): a dict with ``box``, ``leaf``,
        ``merges`` (bottom-up list of ``(kdnode, child, from_box)``: merge
        the image of subtree ``child`` sent by ``from_box``, ordered by
        ``front_child(kdnode, factor)``), ``target`` (box to send the merged
        image to, -1 for the final image) and ``target_kdnode``."""
        box = _posint(box, "box", 0)
        if box >= len(self):
            raise ValueError("box %d of a partition of %d boxes" % (box, len(self)))
        sc = _lib.out_struct(_lib.Schedule)
        core.spsw_partition_schedule(self._handle(), box, byref(sc))
        merges = [(m.kdnode, m.child, getattr(m, "from")) for m in sc.merge[:sc.nmerge]]
        return {"box": sc.box, "leaf": sc.leaf, "merges": merges, "target": sc.target,
                "target_kdnode": sc.target_kdnode}

    def swap_schedule(self, box):
        """Box `box`'s part of binary-swap compositing
        (``spsw_partition_swap_schedule``): a dict with ``fold_to`` /
        ``fold_from`` / ``fold_kdnode`` (-1: none) and ``rounds``, a list of
        ``(kdnode, partner_box, keep)`` (keep 0 or 1: the half of the region
        this box keeps, see spsw.h)."""
        box = _posint(box, "box", 0)
        if box >= len(self):
            raise ValueError("box %d of a partition of %d boxes" % (box, len(self)))
        sc = _lib.out_struct(_lib.SwapSchedule)
        core.spsw_partition_swap_schedule(self._handle(), box, byref(sc))
        return {"box": sc.box, "fold_to": sc.fold_to, "fold_from": sc.fold_from,
                "fold_kdnode": sc.fold_kdnode,
                "rounds": [(r.kdnode, r.partner, r.keep) for r in sc.round[:sc.nrounds]],
                "pieces": sc.pieces}

    def _kdnode(self, k):
        k = _posint(k, "kdnode", 0)
        if k >= core.spsw_partition_node_count(self._handle()):
            raise ValueError("kd node %d of a tree of %d nodes"
                             % (k, core.spsw_partition_node_count(self._handle())))
        return k

    def representative(self, kdnode):
        """The box that represents kd subtree `kdnode` (its leftmost leaf's)."""
        return core.spsw_partition_representative(self._handle(), self._kdnode(kdnode))

    def subtree_box(self, kdnode):
        """The :class:`Box` kd subtree `kdnode` covers."""
        b = _lib.BoxStruct()
        core.spsw_partition_subtree_box(self._handle(), self._kdnode(kdnode), byref(b))
        return _box_from(b)

    def __repr__(self):
        if self.closed:
            return "<spsw.Partition closed>"
        return "<spsw.Partition domain=%r boxes=%d>" % (self.domain, len(self))


def partition(dims_or_volume, n):
    """Partition a domain (a Volume, a numpy array, or dims (x, y, z)) into n
    boxes; see :class:`Partition`."""
    return Partition(dims_or_volume, n)


def bsp_order(partition, factor):
    """Front-to-back order of a partition's boxes for a :class:`Factor`."""
    if not isinstance(partition, Partition):
        raise TypeError("bsp_order needs a spsw.Partition, got %s" % type(partition).__name__)
    return partition.order(factor)
