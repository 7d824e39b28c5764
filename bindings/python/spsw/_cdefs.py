"""Mirrors of the structs, enums and functions of include/spsw.h for ctypes.

Pure declarations (no library is loaded here): every struct field by field
in the header's order, and one table entry per C function with its restype,
argtypes and how its status is checked.  tests/test_structs.py compares
every struct size and field offset with what the C compiler says.
"""

import ctypes
from ctypes import (CFUNCTYPE, POINTER, Structure, c_char, c_char_p, c_double, c_float, c_int,
                    c_long, c_size_t, c_ssize_t, c_uint8, c_uint32, c_uint64, c_ulong, c_ulonglong, c_longlong,
                    c_void_p)

# --------------------------------------------------------------------------- structs
#: Bytes of slack behind every struct the library fills for us (stats, infos,
#: descriptions): a library that appended fields to one of them (the layout
#: test would say so) cannot write past our memory.
OUT_SLACK = 256


def out_struct(T):
    """A zeroed T for the C library to fill, backed by a buffer with slack."""
    return T.from_buffer(bytearray(ctypes.sizeof(T) + OUT_SLACK))


# Mirrors of include/spsw.h, in its order; every field, same names.
class Allocator(Structure):
    _fields_ = [("alloc", CFUNCTYPE(c_void_p, c_void_p, c_size_t)),
                ("free", CFUNCTYPE(None, c_void_p, c_void_p)),
                ("opaque", c_void_p)]


class VolumeDesc(Structure):
    _fields_ = [("dtype", c_int),
                ("dims", c_int * 3),
                ("strides", c_ssize_t * 3),
                ("data", c_void_p),
                ("offset", c_int * 3),
                ("domain", c_int * 3),
                ("spacing", c_double * 3),
                ("copy", c_int)]


class ReadOpts(Structure):
    _fields_ = [("dims", c_int * 3),
                ("dtype", c_int),
                ("header_bytes", c_size_t),
                ("big_endian", c_int),
                ("spacing", c_double * 3),
                ("max_bytes", c_size_t),
                ("array", c_char_p)]


class ReadInfo(Structure):
    _fields_ = [("format", c_char * 16),
                ("file_type", c_int),
                ("dtype", c_int),
                ("dims", c_int * 3),
                ("spacing", c_double * 3),
                ("scl_slope", c_double), ("scl_inter", c_double),
                ("scaled", c_int),
                ("qform_code", c_int), ("sform_code", c_int),
                ("orient_source", c_char * 8),
                ("origin", c_double * 3),
                ("axes", (c_double * 3) * 3),
                ("axcodes", c_char * 4),
                ("extra_volumes", c_int),
                ("whole_extent", c_int * 6),
                ("extent", c_int * 6),
                ("array", c_char * 64)]


class TfPoint(Structure):
    _fields_ = [("value", c_double),
                ("r", c_float), ("g", c_float), ("b", c_float), ("a", c_float)]


class TfInfo(Structure):
    _fields_ = [("entries", c_int),
                ("vmin", c_double), ("vmax", c_double),
                ("g_lo", c_double), ("g_hi", c_double),
                ("table", POINTER(c_float))]


MAX_LIGHTS = 4


class Shading(Structure):
    """``spsw_shading_t``: Phong shading parameters (see spsw.h)."""
    _fields_ = [("enabled", c_int),
                ("ambient", c_float), ("diffuse", c_float), ("specular", c_float),
                ("shininess", c_float),
                ("n_lights", c_int),
                ("light_dir", (c_float * 3) * MAX_LIGHTS),
                ("light_color", (c_float * 3) * MAX_LIGHTS)]


class CameraStruct(Structure):
    _fields_ = [("view", c_double * 16),
                ("projection", c_int),
                ("fov_deg", c_double),
                ("ortho_height", c_double),
                ("width", c_int), ("height", c_int)]


class FactorStruct(Structure):
    _fields_ = [("camera", CameraStruct),
                ("domain", c_int * 3),
                ("spacing", c_double * 3),
                ("axis", c_int), ("iaxis", c_int), ("jaxis", c_int),
                ("kfront", c_int), ("kstep", c_int),
                ("shear_u", c_double), ("shear_v", c_double),
                ("off_u", c_double), ("off_v", c_double),
                ("eye", c_double * 3),
                ("dir", c_double * 3),
                ("width", c_int), ("height", c_int),
                ("warp", c_double * 9),
                ("obj2eye", c_double * 16),
                ("sample_dist", c_double),
                ("supersample", c_int)]


class BoxStruct(Structure):
    _fields_ = [("lo", c_int * 3), ("hi", c_int * 3)]


class HaloSlab(Structure):
    _fields_ = [("box", BoxStruct), ("from", c_int), ("to", c_int)]


class KdNode(Structure):
    _fields_ = [("axis", c_int), ("cut", c_int), ("child", c_int * 2), ("parent", c_int),
                ("box", c_int), ("first", c_int), ("count", c_int)]


SPSW_MAX_MERGES = 64


class MergeStep(Structure):
    _fields_ = [("kdnode", c_int), ("child", c_int), ("from", c_int)]


class Schedule(Structure):
    _fields_ = [("box", c_int), ("leaf", c_int), ("nmerge", c_int),
                ("merge", MergeStep * SPSW_MAX_MERGES),
                ("target", c_int), ("target_kdnode", c_int)]


class SwapRound(Structure):
    _fields_ = [("kdnode", c_int), ("partner", c_int), ("keep", c_int)]


class SwapSchedule(Structure):
    _fields_ = [("box", c_int), ("fold_to", c_int), ("fold_from", c_int), ("fold_kdnode", c_int),
                ("nrounds", c_int), ("round", SwapRound * SPSW_MAX_MERGES), ("pieces", c_int)]


class Rect(Structure):
    _fields_ = [("x", c_int), ("y", c_int), ("w", c_int), ("h", c_int)]


class PlaneStruct(Structure):
    _fields_ = [("x", c_int), ("y", c_int), ("w", c_int), ("h", c_int),
                ("stride", c_size_t),
                ("rgba", POINTER(c_float))]


#: ``spsw_warp_fn``
WARP_FN = CFUNCTYPE(c_int, c_void_p, POINTER(FactorStruct), POINTER(PlaneStruct),
                    POINTER(c_float), POINTER(c_uint8), c_int, c_int, c_size_t)


class RenderOpts(Structure):
    _fields_ = [("parts", c_int),
                ("method", c_int),
                ("step", c_float),
                ("background", c_float * 4),
                ("warp", WARP_FN),
                ("warp_user", c_void_p),
                ("supersample", c_int)]


class CacheInfo(Structure):
    _fields_ = [("bytes", c_size_t), ("voxels", c_size_t), ("runs", c_size_t), ("entries", c_int),
                ("builds", c_ulong), ("hits", c_ulong), ("slabbed", c_ulong), ("slabs_skipped", c_ulong)]


class Stats(Structure):
    _fields_ = [("factor_ms", c_double), ("render_ms", c_double),
                ("composite_ms", c_double), ("warp_ms", c_double), ("total_ms", c_double),
                ("base_width", c_int), ("base_height", c_int),
                ("parts", c_int)]


#: (C type name, ctypes mirror) for the struct-layout test.
CORE_STRUCTS = [
    ("spsw_allocator_t", Allocator),
    ("spsw_cache_info_t", CacheInfo),
    ("spsw_volume_desc_t", VolumeDesc),
    ("spsw_read_opts_t", ReadOpts),
    ("spsw_read_info_t", ReadInfo),
    ("spsw_tf_point_t", TfPoint),
    ("spsw_tf_info_t", TfInfo),
    ("spsw_shading_t", Shading),
    ("spsw_camera_t", CameraStruct),
    ("spsw_factor_t", FactorStruct),
    ("spsw_box_t", BoxStruct),
    ("spsw_halo_slab_t", HaloSlab),
    ("spsw_kdnode_t", KdNode),
    ("spsw_merge_step_t", MergeStep),
    ("spsw_schedule_t", Schedule),
    ("spsw_rect_t", Rect),
    ("spsw_plane_t", PlaneStruct),
    ("spsw_render_opts_t", RenderOpts),
    ("spsw_stats_t", Stats),
]

# enums
SPSW_U8, SPSW_U16, SPSW_F32 = 1, 2, 3
SPSW_I8, SPSW_I16, SPSW_I32, SPSW_U32, SPSW_F64 = 4, 5, 6, 7, 8
SPSW_PARALLEL, SPSW_PERSPECTIVE = 0, 1
SPSW_SHEARWARP, SPSW_RAYCAST = 0, 1
SPSW_AXIS_POS_X, SPSW_AXIS_POS_Y, SPSW_AXIS_POS_Z = 0, 1, 2
SPSW_AXIS_NEG_X, SPSW_AXIS_NEG_Y, SPSW_AXIS_NEG_Z = 3, 4, 5

# opaque handle types: distinct pointer types, so a tf cannot be passed as a volume
class _Opaque(Structure):
    _fields_ = []


def _opaque(name):
    return type(name, (_Opaque,), {})


VolumeP = POINTER(_opaque("spsw_volume"))
TfP = POINTER(_opaque("spsw_tf"))
PartitionP = POINTER(_opaque("spsw_partition"))
RendererP = POINTER(_opaque("spsw_renderer"))
AllocP = POINTER(Allocator)

_int3 = POINTER(c_int)          # const int v[3]
_dbl3 = POINTER(c_double)       # const double v[3]
_fP = POINTER(FactorStruct)
_plP = POINTER(PlaneStruct)
_u8P = POINTER(c_uint8)
_fltP = POINTER(c_float)

PLAIN, RENDERER = "plain", "renderer"

# name: (restype, argtypes, check); check is None (no status), PLAIN, RENDERER or
# ("buffer", index of the err argument).
CORE_API = {
    "spsw_version_string": (c_char_p, [], None),
    "spsw_version_number": (c_int, [], None),
    "spsw_strerror": (c_char_p, [c_int], None),
    "spsw_errname": (c_char_p, [c_int], None),
    "spsw_dtype_size": (c_size_t, [c_int], None),
    "spsw_volume_create": (c_int, [POINTER(VolumeP), POINTER(VolumeDesc), AllocP], PLAIN),
    "spsw_volume_destroy": (None, [VolumeP], None),
    "spsw_volume_set_data": (c_int, [VolumeP, c_void_p], PLAIN),
    "spsw_volume_touch": (c_int, [VolumeP], PLAIN),
    "spsw_volume_generation": (c_ulonglong, [VolumeP], None),
    "spsw_volume_get_desc": (c_int, [VolumeP, POINTER(VolumeDesc)], PLAIN),
    "spsw_volume_minmax": (c_int, [VolumeP, POINTER(c_double), POINTER(c_double)], PLAIN),
    "spsw_volume_copy_region": (c_int, [VolumeP, _int3, _int3, c_void_p, c_size_t], PLAIN),
    "spsw_volume_percentiles": (c_int, [VolumeP, c_double, c_double, POINTER(c_double),
                                        POINTER(c_double)], PLAIN),
    "spsw_volume_default_range": (c_int, [VolumeP, c_int, POINTER(c_double), POINTER(c_double)],
                                  PLAIN),
    "spsw_volume_read": (c_int, [POINTER(VolumeP), c_char_p, POINTER(ReadOpts),
                                 c_char_p, c_size_t], ("buffer", 3)),
    "spsw_volume_read_alloc": (c_int, [POINTER(VolumeP), c_char_p, POINTER(ReadOpts), AllocP,
                                       POINTER(ReadInfo), c_char_p, c_size_t], ("buffer", 5)),
    "spsw_volume_read_info": (c_int, [POINTER(VolumeP), c_char_p, POINTER(ReadOpts),
                                      POINTER(ReadInfo), c_char_p, c_size_t], ("buffer", 4)),
    "spsw_volume_read_header": (c_int, [c_char_p, POINTER(ReadOpts), POINTER(ReadInfo), c_char_p, c_size_t],
                                ("buffer", 3)),
    "spsw_volume_read_region": (c_int, [POINTER(VolumeP), c_char_p, POINTER(BoxStruct), POINTER(ReadOpts),
                                        c_char_p, c_size_t], ("buffer", 4)),
    "spsw_volume_read_region_into": (c_int, [c_char_p, POINTER(BoxStruct), POINTER(ReadOpts), c_void_p, c_size_t,
                                             POINTER(c_int), c_char_p, c_size_t], ("buffer", 6)),
    "spsw_file_type_name": (c_char_p, [c_int], None),
    "spsw_volume_synthetic": (c_int, [POINTER(VolumeP), c_char_p, c_int, AllocP], PLAIN),
    "spsw_tf_create": (c_int, [POINTER(TfP), c_int, c_double, c_double, AllocP], PLAIN),
    "spsw_tf_destroy": (None, [TfP], None),
    "spsw_tf_create_default": (c_int, [POINTER(TfP), c_double, c_double, AllocP], PLAIN),
    "spsw_tf_set_points": (c_int, [TfP, POINTER(TfPoint), c_int], PLAIN),
    "spsw_tf_set_gradient_ramp": (c_int, [TfP, c_double, c_double], PLAIN),
    "spsw_tf_set_table": (c_int, [TfP, _fltP, c_int], PLAIN),
    "spsw_tf_get_info": (c_int, [TfP, POINTER(TfInfo)], PLAIN),
    "spsw_tf_read": (c_int, [POINTER(TfP), c_char_p, c_double, c_double, AllocP,
                             c_char_p, c_size_t], ("buffer", 5)),
    "spsw_tf_create_preset": (c_int, [POINTER(TfP), c_char_p, c_char_p, c_double, c_double, c_int,
                                      AllocP, c_char_p, c_size_t], ("buffer", 7)),
    "spsw_tf_colormap_names": (POINTER(c_char_p), [], None),
    "spsw_tf_preset_names": (POINTER(c_char_p), [], None),
    "spsw_shading_default": (None, [POINTER(Shading)], None),
    "spsw_camera_lookat": (c_int, [POINTER(CameraStruct), _dbl3, _dbl3, _dbl3, c_double,
                                   c_double, c_int, c_int], PLAIN),
    "spsw_camera_orbit": (c_int, [POINTER(CameraStruct), _int3, _dbl3, c_double, c_double,
                                  c_double, c_double, c_int, c_int], PLAIN),
    "spsw_camera_orbit_axis": (c_int, [POINTER(CameraStruct), _int3, _dbl3, c_int, c_double,
                                       c_double, c_double, c_double, c_int, c_int], PLAIN),
    "spsw_camera_zoom": (c_int, [POINTER(CameraStruct), c_double], PLAIN),
    # named views and fitting (lib/core/views.c)
    "spsw_view_names": (POINTER(c_char_p), [], None),
    "spsw_view_is_anatomical": (c_int, [c_char_p], None),
    "spsw_view_frame": (c_int, [c_char_p, POINTER(c_double * 3), _dbl3, _dbl3, _dbl3], PLAIN),
    "spsw_camera_view": (c_int, [POINTER(CameraStruct), c_char_p, POINTER(c_double * 3), _int3,
                                 _dbl3, c_double, c_double, c_int, c_int], PLAIN),
    "spsw_camera_orbit_superior": (c_int, [POINTER(CameraStruct), POINTER(c_double * 3), _int3,
                                           _dbl3, c_double, c_double, c_double, c_double, c_int,
                                           c_int], PLAIN),
    "spsw_volume_visible_box": (c_int, [VolumeP, TfP, POINTER(BoxStruct)], None),
    "spsw_camera_fit_box": (c_int, [POINTER(CameraStruct), _int3, _dbl3, POINTER(BoxStruct),
                                    c_double], PLAIN),
    "spsw_factor_compute": (c_int, [_fP, POINTER(CameraStruct), _int3, _dbl3], PLAIN),
    "spsw_factor_compute_supersampled": (c_int, [_fP, POINTER(CameraStruct), _int3, _dbl3, c_int], PLAIN),
    "spsw_factor_coverage": (c_int, [_fP, POINTER(c_double * 3)], PLAIN),
    "spsw_factor_slice": (None, [_fP, c_int, POINTER(c_double), POINTER(c_double),
                                 POINTER(c_double)], None),
    "spsw_partition_create": (c_int, [POINTER(PartitionP), _int3, c_int, AllocP], PLAIN),
    "spsw_partition_from_boxes": (c_int, [POINTER(PartitionP), _int3, POINTER(BoxStruct), c_int,
                                          AllocP, c_char_p, c_size_t], ("buffer", 5)),
    "spsw_partition_destroy": (None, [PartitionP], None),
    "spsw_halo_schedule": (c_int, [_int3, POINTER(BoxStruct), POINTER(BoxStruct), c_int,
                                   POINTER(HaloSlab), c_int, POINTER(c_int), c_char_p, c_size_t],
                           ("buffer", 7)),
    "spsw_halo_voxels": (c_longlong, [POINTER(HaloSlab), c_int, c_int, c_int], None),
    "spsw_box_meet": (c_int, [POINTER(BoxStruct), POINTER(BoxStruct), POINTER(BoxStruct)], None),
    "spsw_box_pieces": (c_int, [POINTER(BoxStruct), POINTER(BoxStruct), POINTER(c_int), POINTER(BoxStruct),
                                POINTER(c_int)], None),
    "spsw_box_pieces_order": (c_int, [POINTER(BoxStruct), c_int, _fP, POINTER(c_int)], None),
    "spsw_partition_count": (c_int, [PartitionP], PLAIN),
    "spsw_partition_node_count": (c_int, [PartitionP], PLAIN),
    "spsw_partition_get_domain": (c_int, [PartitionP, _int3], PLAIN),
    "spsw_partition_box": (c_int, [PartitionP, c_int, POINTER(BoxStruct), POINTER(BoxStruct)],
                           PLAIN),
    "spsw_partition_node": (c_int, [PartitionP, c_int, POINTER(KdNode)], PLAIN),
    "spsw_partition_front_child": (c_int, [PartitionP, c_int, _fP], PLAIN),
    "spsw_partition_order": (c_int, [PartitionP, _fP, POINTER(c_int)], PLAIN),
    "spsw_box_ghost": (None, [POINTER(BoxStruct), _int3, POINTER(BoxStruct)], None),
    "spsw_partition_schedule": (c_int, [PartitionP, c_int, POINTER(Schedule)], PLAIN),
    "spsw_partition_representative": (c_int, [PartitionP, c_int], PLAIN),
    "spsw_partition_subtree_box": (c_int, [PartitionP, c_int, POINTER(BoxStruct)], PLAIN),
    "spsw_partition_swap_schedule": (c_int, [PartitionP, c_int, POINTER(SwapSchedule)], PLAIN),
    "spsw_rect_half": (None, [POINTER(Rect), c_int, POINTER(Rect)], None),
    "spsw_swap_region": (None, [POINTER(SwapSchedule), POINTER(Rect), c_int, POINTER(Rect)], None),
    "spsw_plane_alloc": (c_int, [_plP, POINTER(Rect), AllocP], PLAIN),
    "spsw_plane_free": (None, [_plP, AllocP], None),
    "spsw_plane_clear": (None, [_plP], None),
    "spsw_rect_union": (None, [POINTER(Rect), POINTER(Rect), POINTER(Rect)], None),
    "spsw_composite_over": (c_int, [_plP, _plP, _plP], PLAIN),
    "spsw_plane_merge": (c_int, [_plP, _plP, c_int], PLAIN),
    "spsw_composite_tree": (c_int, [PartitionP, _fP, _plP, _plP, AllocP], PLAIN),
    "spsw_plane_merge_mode": (c_int, [_plP, _plP, c_int, c_int], PLAIN),
    "spsw_plane_sparse_bound": (c_size_t, [c_int, c_int], None),
    "spsw_plane_encode_sparse": (c_int, [_plP, c_void_p, c_size_t, POINTER(c_size_t)], PLAIN),
    "spsw_plane_sparse_check": (c_int, [POINTER(Rect), c_void_p, c_size_t, POINTER(c_size_t)], PLAIN),
    "spsw_plane_merge_sparse": (c_int, [_plP, POINTER(Rect), c_void_p, c_size_t, c_int, c_int], PLAIN),
    "spsw_plane_encode_sparse_active": (c_int, [_plP, POINTER(Rect), c_void_p, c_size_t, POINTER(c_size_t)],
                                        PLAIN),
    "spsw_plane_merge_sparse_extent": (c_int, [_plP, POINTER(Rect), c_void_p, c_size_t, c_int, c_int,
                                               POINTER(Rect)], PLAIN),
    "spsw_plane_place_sparse": (c_int, [_plP, POINTER(Rect), c_void_p, c_size_t, c_int], PLAIN),
    "spsw_composite_tree_mode": (c_int, [PartitionP, _fP, _plP, _plP, AllocP, c_int], PLAIN),
    "spsw_plane_project_finish": (c_int, [_plP, c_int, TfP], PLAIN),
    "spsw_renderer_set_mode": (c_int, [RendererP, c_int], RENDERER),
    "spsw_renderer_get_mode": (c_int, [RendererP], None),
    "spsw_mode_name": (c_char_p, [c_int], None),
    "spsw_renderer_set_crop": (c_int, [RendererP, POINTER(BoxStruct)], RENDERER),
    "spsw_renderer_set_clip_planes": (c_int, [RendererP, c_void_p, c_int], RENDERER),
    "spsw_partition_create_region": (c_int, [POINTER(PartitionP), POINTER(c_int), POINTER(BoxStruct), c_int,
                                             AllocP], PLAIN),
    "spsw_mode_parse": (c_int, [c_char_p, POINTER(c_int)], PLAIN),
    "spsw_renderer_create": (c_int, [POINTER(RendererP), AllocP], PLAIN),
    "spsw_renderer_destroy": (None, [RendererP], None),
    "spsw_renderer_set_tf": (c_int, [RendererP, TfP], RENDERER),
    "spsw_renderer_set_shading": (c_int, [RendererP, POINTER(Shading)], RENDERER),
    "spsw_renderer_set_ert": (c_int, [RendererP, c_float], RENDERER),
    "spsw_renderer_set_threads": (c_int, [RendererP, c_int], RENDERER),
    "spsw_renderer_get_threads": (c_int, [RendererP], None),
    "spsw_renderer_set_cache_limit": (c_int, [RendererP, c_size_t], RENDERER),
    "spsw_renderer_get_cache_info": (c_int, [RendererP, POINTER(CacheInfo)], RENDERER),
    "spsw_renderer_set_exact": (c_int, [RendererP, c_int], RENDERER),
    "spsw_renderer_errmsg": (c_char_p, [RendererP], None),
    "spsw_box_footprint": (c_int, [_fP, POINTER(BoxStruct), POINTER(Rect)], PLAIN),
    "spsw_render_box": (c_int, [RendererP, VolumeP, _fP, POINTER(BoxStruct), _plP], RENDERER),
    "spsw_raycast_footprint": (c_int, [_fP, POINTER(BoxStruct), POINTER(Rect)], PLAIN),
    "spsw_raycast_box": (c_int, [RendererP, VolumeP, _fP, POINTER(BoxStruct), c_float, _plP],
                         RENDERER),
    "spsw_warp_cpu": (c_int, [_fP, _plP, _fltP, _u8P, c_int, c_int, c_size_t], PLAIN),
    "spsw_plane_to_rgba8": (c_int, [_plP, _fltP, _u8P, c_int, c_int, c_size_t], PLAIN),
    "spsw_render_opts_default": (None, [POINTER(RenderOpts)], None),
    "spsw_render_image": (c_int, [RendererP, VolumeP, POINTER(CameraStruct),
                                  POINTER(RenderOpts), _u8P, c_size_t, POINTER(Stats)],
                          RENDERER),
    "spsw_write_png": (c_int, [c_char_p, _u8P, c_int, c_int, c_size_t], PLAIN),
    "spsw_encode_png": (c_int, [_u8P, c_int, c_int, c_size_t, POINTER(_u8P),
                                POINTER(c_size_t)], PLAIN),
    "spsw_free": (None, [c_void_p], None),
}




# --------------------------------------------------------------------------- GL warp (spsw_gl.h)
class GlwarpOpts(Structure):
    _fields_ = [("threads", c_int), ("reserved", c_int * 4)]


class GlwarpInfo(Structure):
    _fields_ = [("renderer", c_char_p), ("version", c_char_p), ("texture_format", c_char_p),
                ("max_texture_size", c_int), ("max_screen_size", c_int)]


GlwarpP = POINTER(_opaque("spsw_glwarp"))

GL_STRUCTS = [("spsw_glwarp_opts_t", GlwarpOpts), ("spsw_glwarp_info_t", GlwarpInfo)]

GL_API = {
    "spsw_glwarp_create": (c_int, [POINTER(GlwarpP), POINTER(GlwarpOpts), c_char_p, c_size_t],
                           ("buffer", 2)),
    "spsw_glwarp_create_alloc": (c_int, [POINTER(GlwarpP), POINTER(GlwarpOpts), AllocP, c_char_p,
                                         c_size_t], ("buffer", 3)),
    "spsw_glwarp_destroy": (None, [GlwarpP], None),
    "spsw_glwarp_errmsg": (c_char_p, [GlwarpP], None),
    "spsw_glwarp_warp": (c_int, [c_void_p, _fP, _plP, _fltP, _u8P, c_int, c_int, c_size_t],
                         ("errmsg", "spsw_glwarp_errmsg")),
    "spsw_glwarp_get_info": (c_int, [GlwarpP, POINTER(GlwarpInfo)],
                             ("errmsg", "spsw_glwarp_errmsg")),
}


# --------------------------------------------------------------------------- transport (spsw_net.h)
SPSW_LOG_ERROR, SPSW_LOG_WARN, SPSW_LOG_INFO, SPSW_LOG_DEBUG = 0, 1, 2, 3

#: ``spsw_log_fn``
LOG_FN = CFUNCTYPE(None, c_void_p, c_int, c_char_p)


class NetLimits(Structure):
    _fields_ = [("max_msg_bytes", c_size_t), ("max_volume_bytes", c_size_t),
                ("chunk_bytes", c_size_t), ("max_image_side", c_int), ("max_nodes", c_int),
                ("max_tf_entries", c_int), ("hwm", c_int)]


class NetStats(Structure):
    _fields_ = [(n, c_uint64) for n in (
        "msgs_in", "msgs_out", "bytes_in", "bytes_out", "dropped", "dropped_malformed",
        "dropped_version", "dropped_unknown", "dropped_oversize", "dropped_stale",
        "dropped_unexpected")]


class NetCurve(Structure):
    _fields_ = [("server_public", c_char_p), ("server_secret", c_char_p),
                ("client_public", c_char_p), ("client_secret", c_char_p)]


class ServerOpts(Structure):
    _fields_ = [("bind", c_char_p), ("nodes", c_int), ("volume", VolumeP),
                ("startup_timeout_ms", c_int), ("frame_timeout_ms", c_int),
                ("heartbeat_ms", c_int), ("limits", NetLimits), ("curve", NetCurve),
                ("log", LOG_FN), ("log_user", c_void_p), ("log_level", c_int),
                ("zmq_context", c_void_p), ("alloc", AllocP),
                ("volume_path", c_char_p), ("read_opts", POINTER(ReadOpts)), ("distribute", c_int)]


class ServerFrameStats(Structure):
    _fields_ = [("frame", c_uint32), ("total_ms", c_double), ("nodes_ms", c_double),
                ("render_max_ms", c_double), ("merge_max_ms", c_double),
                ("warp_ms", c_double), ("base_width", c_int), ("base_height", c_int),
                ("final_rect", Rect)]


class ServerNodeInfo(Structure):
    _fields_ = [("index", c_int), ("pid", c_long), ("host", c_char * 64),
                ("endpoint", c_char * 256), ("owned", BoxStruct), ("ghost", BoxStruct)]


class NodeOpts(Structure):
    _fields_ = [("connect", c_char_p), ("listen", c_char_p), ("threads", c_int),
                ("server_timeout_ms", c_int), ("limits", NetLimits), ("curve", NetCurve),
                ("log", LOG_FN), ("log_user", c_void_p), ("log_level", c_int),
                ("zmq_context", c_void_p), ("alloc", AllocP), ("user_rank", c_int)]


ServerP = POINTER(_opaque("spsw_server"))
NodeP = POINTER(_opaque("spsw_node"))

NET_STRUCTS = [("spsw_net_limits_t", NetLimits), ("spsw_net_stats_t", NetStats),
               ("spsw_net_curve_t", NetCurve), ("spsw_server_opts_t", ServerOpts),
               ("spsw_server_frame_stats_t", ServerFrameStats),
               ("spsw_server_node_info_t", ServerNodeInfo), ("spsw_node_opts_t", NodeOpts)]

_SRV = ("errmsg", "spsw_server_errmsg")
_NODE = ("errmsg", "spsw_node_errmsg")

NET_API = {
    "spsw_net_limits_default": (None, [POINTER(NetLimits)], None),
    "spsw_server_opts_default": (None, [POINTER(ServerOpts)], None),
    "spsw_server_create": (c_int, [POINTER(ServerP), POINTER(ServerOpts), c_char_p, c_size_t],
                           ("buffer", 2)),
    "spsw_server_destroy": (None, [ServerP], None),
    "spsw_server_endpoint": (c_char_p, [ServerP], None),
    "spsw_server_start": (c_int, [ServerP], _SRV),
    "spsw_server_set_tf": (c_int, [ServerP, TfP], _SRV),
    "spsw_server_set_shading": (c_int, [ServerP, POINTER(Shading)], _SRV),
    "spsw_server_set_ert": (c_int, [ServerP, c_float], _SRV),
    "spsw_server_set_mode": (c_int, [ServerP, c_int], _SRV),
    "spsw_server_set_crop": (c_int, [ServerP, POINTER(BoxStruct)], _SRV),
    "spsw_server_set_method": (c_int, [ServerP, c_int, c_float], _SRV),
    "spsw_server_set_supersample": (c_int, [ServerP, c_int], _SRV),
    "spsw_server_set_compositing": (c_int, [ServerP, c_int], _SRV),
    "spsw_server_get_compositing": (c_int, [ServerP], None),
    "spsw_server_last_compositing": (c_int, [ServerP], None),
    "spsw_server_set_clip_planes": (c_int, [ServerP, c_void_p, c_int], _SRV),
    "spsw_server_set_warp": (c_int, [ServerP, WARP_FN, c_void_p], _SRV),
    "spsw_server_render_frame": (c_int, [ServerP, POINTER(CameraStruct), _fltP, _u8P, c_size_t,
                                         POINTER(ServerFrameStats)], _SRV),
    "spsw_server_poll": (c_int, [ServerP, c_int], _SRV),
    "spsw_server_last_base": (c_int, [ServerP, POINTER(_plP), POINTER(_fP)], _SRV),
    "spsw_server_stop": (c_int, [ServerP], _SRV),
    "spsw_server_errmsg": (c_char_p, [ServerP], None),
    "spsw_server_get_stats": (c_int, [ServerP, POINTER(NetStats)], _SRV),
    "spsw_server_node_info": (c_int, [ServerP, c_int, POINTER(ServerNodeInfo)], _SRV),
    "spsw_node_opts_default": (None, [POINTER(NodeOpts)], None),
    "spsw_node_create": (c_int, [POINTER(NodeP), POINTER(NodeOpts), c_char_p, c_size_t],
                         ("buffer", 2)),
    "spsw_node_create_insitu": (c_int, [POINTER(NodeP), POINTER(NodeOpts), VolumeP,
                                        POINTER(BoxStruct), c_char_p, c_size_t], ("buffer", 4)),
    "spsw_node_destroy": (None, [NodeP], None),
    "spsw_node_endpoint": (c_char_p, [NodeP], None),
    "spsw_node_poll": (c_int, [NodeP, c_int], _NODE),
    "spsw_node_run": (c_int, [NodeP], _NODE),
    "spsw_node_index": (c_int, [NodeP], None),
    "spsw_node_errmsg": (c_char_p, [NodeP], None),
    "spsw_node_get_stats": (c_int, [NodeP, POINTER(NetStats)], _NODE),
}


# --------------------------------------------------------------------------- in situ (spsw_net.h)
SPSW_INSITU_RENDERED = 1
SPSW_INSITU_STOPPED = 2


class InsituBlock(Structure):
    _fields_ = [("data", c_void_p), ("dtype", c_int), ("strides", c_ssize_t * 3),
                ("owned_lo", c_int * 3), ("owned_hi", c_int * 3),
                ("halo_lo", c_int * 3), ("halo_hi", c_int * 3),
                ("domain", c_int * 3), ("spacing", c_double * 3)]


class InsituOpts(Structure):
    _fields_ = [("node", NodeOpts), ("every", c_int), ("stall_ms", c_int),
                ("report_range", c_int)]


class InsituStats(Structure):
    _fields_ = [("steps", c_uint64), ("frames_rendered", c_uint64), ("frames_missed", c_uint64),
                ("reports_sent", c_uint64), ("reports_dropped", c_uint64),
                ("max_call_ms", c_double), ("halo_bytes_sent", c_uint64),
                ("halo_bytes_received", c_uint64), ("halo_late", c_uint64),
                ("halo_stage_bytes", c_size_t)]


class ServerStepInfo(Structure):
    _fields_ = [("step", c_uint64), ("reported_step", c_uint64), ("lead", c_int),
                ("skipped", c_uint64), ("have_range", c_int), ("vmin", c_double),
                ("vmax", c_double)]


InsituP = POINTER(_opaque("spsw_insitu"))

INSITU_STRUCTS = [("spsw_insitu_block_t", InsituBlock), ("spsw_insitu_opts_t", InsituOpts),
                  ("spsw_insitu_stats_t", InsituStats),
                  ("spsw_server_step_info_t", ServerStepInfo)]


INSITU_API = {
    "spsw_insitu_opts_default": (None, [POINTER(InsituOpts)], None),
    "spsw_insitu_create": (c_int, [POINTER(InsituP), POINTER(InsituOpts), POINTER(InsituBlock),
                                   c_char_p, c_size_t], ("buffer", 3)),
    "spsw_insitu_destroy": (None, [InsituP], None),
    "spsw_insitu_step": (c_int, [InsituP, c_uint64, c_void_p], "insitu"),
    "spsw_insitu_poll": (c_int, [InsituP, c_int], "insitu"),
    "spsw_insitu_get_stats": (c_int, [InsituP, POINTER(InsituStats)], "insitu"),
    "spsw_insitu_node": (NodeP, [InsituP], None),
    "spsw_server_insitu_enable": (c_int, [ServerP, c_int], _SRV),
    "spsw_server_render_step": (c_int, [ServerP, POINTER(CameraStruct), _fltP, _u8P, c_size_t,
                                        c_uint64, POINTER(ServerStepInfo),
                                        POINTER(ServerFrameStats)], _SRV),
    "spsw_server_insitu_range": (c_int, [ServerP, POINTER(c_double), POINTER(c_double)], _SRV),
}


# --------------------------------------------------------------------------- control channel (spsw_control.h)
SPSW_CONTROL_CAMERA, SPSW_CONTROL_TF, SPSW_CONTROL_MODE, SPSW_CONTROL_STOP = 1, 2, 4, 8
SPSW_CONTROL_TF_PROGRAM_RANGE = 16


class ControlOpts(Structure):
    _fields_ = [("bind", c_char_p), ("curve", NetCurve), ("max_side", c_int),
                ("max_tf_entries", c_int), ("max_waiting", c_int), ("hwm", c_int),
                ("log", LOG_FN), ("log_user", c_void_p), ("log_level", c_int)]


class ControlRequest(Structure):
    _fields_ = [("flags", c_uint32), ("serial", c_uint32), ("camera", CameraStruct),
                ("mode", c_int), ("tf_entries", c_int), ("tf_vmin", c_double),
                ("tf_vmax", c_double), ("tf_table", POINTER(c_float))]


class ControlMeta(Structure):
    _fields_ = [("frame", c_uint64), ("step", c_uint64), ("sim_time", c_double),
                ("serial", c_uint32), ("insitu", c_uint32), ("total_ms", c_double),
                ("nodes_ms", c_double), ("render_ms", c_double), ("merge_ms", c_double),
                ("warp_ms", c_double), ("vmin", c_double), ("vmax", c_double),
                ("width", c_int), ("height", c_int), ("camera", CameraStruct)]


ControlP = POINTER(_opaque("spsw_control"))
ControlClientP = POINTER(_opaque("spsw_control_client"))

CONTROL_STRUCTS = [("spsw_control_opts_t", ControlOpts), ("spsw_control_request_t", ControlRequest),
                   ("spsw_control_meta_t", ControlMeta)]

# Functions whose status the caller reads itself (a refusal is an answer,
# not an exception) have no errcheck.
CONTROL_API = {
    "spsw_control_opts_default": (None, [POINTER(ControlOpts)], None),
    "spsw_control_create": (c_int, [POINTER(ControlP), POINTER(ControlOpts), c_char_p, c_size_t],
                            ("buffer", 2)),
    "spsw_control_destroy": (None, [ControlP], None),
    "spsw_control_endpoint": (c_char_p, [ControlP], None),
    "spsw_control_poll": (c_int, [ControlP, c_int, POINTER(ControlRequest)], None),
    "spsw_control_publish": (c_int, [ControlP, _u8P, c_int, c_int, c_size_t, POINTER(ControlMeta)],
                             None),
    "spsw_control_get_stats": (c_int, [ControlP, POINTER(NetStats)], None),
    "spsw_control_client_create": (c_int, [POINTER(ControlClientP), c_char_p, POINTER(NetCurve),
                                           c_char_p, c_size_t], ("buffer", 3)),
    "spsw_control_client_destroy": (None, [ControlClientP], None),
    "spsw_control_client_set": (c_int, [ControlClientP, POINTER(ControlRequest), c_int], None),
    "spsw_control_client_fetch": (c_int, [ControlClientP, c_uint64, c_int, c_int,
                                          POINTER(ControlMeta)], None),
    "spsw_control_client_image": (c_void_p, [ControlClientP], None),
    "spsw_control_client_raw": (c_int, [ControlClientP, c_char_p, c_size_t, c_int, c_char_p,
                                        c_size_t, POINTER(c_size_t)], None),
    "spsw_control_client_errmsg": (c_char_p, [ControlClientP], None),
}
