"""The C declarations of include/citra.h, mirrored for ctypes.

Struct classes carry the C names so that python/tests/test_header.py can
match them against the header one to one (field order, types, sizes and
offsets compiled by the C compiler), and FUNCTIONS lists every exported
function with its return and argument types. Nothing here calls the library.
"""
from __future__ import annotations

import ctypes as C

# The header this mirror was written against (CITRA_VERSION_*). The library
# must report the same major.minor (checked when it is loaded).
HEADER_VERSION = (0, 1, 0)

# Enums are passed as uint32_t arguments and returned as citra_status, a C
# enum (4 bytes, values 0-15): both are read as unsigned 32-bit integers.
status_t = C.c_uint32

# Opaque handles (citra_model *, citra_map *, citra_scene *).
handle_t = C.c_void_p


# Structs with a leading `size` (the ones that may grow): the caller sets it
# to ctypes.sizeof(...) (sized() below does); arrays of them are passed with
# their element size.
class citra_map_options(C.Structure):
    _fields_ = [("size", C.c_size_t), ("left_handed", C.c_bool), ("origin_lat", C.c_double),
                ("origin_lon", C.c_double), ("junctions_from_lanes", C.c_bool)]


class citra_point(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double)]


class citra_polygon(C.Structure):
    _fields_ = [("points", C.POINTER(citra_point)), ("len", C.c_size_t)]


class citra_polyline(C.Structure):
    _fields_ = [("points", C.POINTER(citra_point)), ("len", C.c_size_t), ("kind", C.c_uint32)]


class citra_stop_line(C.Structure):
    _fields_ = [("a", citra_point), ("b", citra_point), ("direction", citra_point), ("light_id", C.c_char_p)]


class citra_lane(C.Structure):
    _fields_ = [("id", C.c_char_p), ("points", C.POINTER(citra_point)), ("len", C.c_size_t), ("width", C.c_double),
                ("speed_limit", C.c_double), ("successors", C.POINTER(C.c_size_t)), ("successor_count", C.c_size_t),
                ("left", C.c_int64), ("right", C.c_int64)]


class citra_yield_line(C.Structure):
    _fields_ = [("a", citra_point), ("b", citra_point), ("direction", citra_point), ("share", C.c_double)]


class citra_map_geometry(C.Structure):
    _fields_ = [("size", C.c_size_t), ("polygons", C.POINTER(citra_polygon)), ("polygon_count", C.c_size_t),
                ("triangles", C.POINTER(citra_point)), ("triangle_count", C.c_size_t),
                ("boundaries", C.POINTER(citra_polyline)), ("boundary_count", C.c_size_t),
                ("stop_lines", C.POINTER(citra_stop_line)), ("stop_line_count", C.c_size_t),
                ("lanes", C.POINTER(citra_lane)), ("lane_count", C.c_size_t),
                ("yield_lines", C.POINTER(citra_yield_line)), ("yield_line_count", C.c_size_t)]


class citra_bounds(C.Structure):
    _fields_ = [("min_x", C.c_double), ("min_y", C.c_double), ("max_x", C.c_double), ("max_y", C.c_double)]


class citra_model_info(C.Structure):
    _fields_ = [("size", C.c_size_t), ("raster_width", C.c_uint32), ("raster_height", C.c_uint32), ("raster_channels", C.c_uint32),
                ("meters_per_pixel", C.c_double), ("ego_col", C.c_double), ("ego_row", C.c_double),
                ("recurrent_size", C.c_size_t), ("latent_size", C.c_size_t),
                ("max_acceleration", C.c_double), ("max_deceleration", C.c_double),
                ("max_steering", C.c_double), ("max_speed", C.c_double)]


class citra_view(C.Structure):
    _fields_ = [("center_x", C.c_double), ("center_y", C.c_double), ("meters_per_pixel", C.c_double),
                ("width", C.c_uint32), ("height", C.c_uint32)]


class citra_scene_config(C.Structure):
    _fields_ = [("size", C.c_size_t), ("seed", C.c_uint64), ("event_mask", C.c_uint32)]


class citra_agent_config(C.Structure):
    _fields_ = [("size", C.c_size_t), ("length", C.c_double), ("width", C.c_double),
                ("rear_axle_offset", C.c_double)]


class citra_raster_spec(C.Structure):
    _fields_ = [("size", C.c_size_t), ("width", C.c_uint32), ("height", C.c_uint32), ("meters_per_pixel", C.c_double),
                ("ego_col", C.c_double), ("ego_row", C.c_double), ("channels", C.c_char_p)]


class citra_agent_state(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double), ("heading", C.c_double), ("speed", C.c_double)]


class citra_agent_action(C.Structure):
    _fields_ = [("acceleration", C.c_double), ("steering", C.c_double)]


class citra_step_timings(C.Structure):
    _fields_ = [("size", C.c_size_t), ("render", C.c_double), ("model", C.c_double), ("kinematics_and_checks", C.c_double)]


# A leading `size`: set it to ctypes.sizeof(citra_step_rules).
class citra_step_rules(C.Structure):
    _fields_ = [("size", C.c_size_t), ("dt", C.c_double), ("waypoint_radius", C.c_double),
                ("target_speed_tolerance", C.c_double)]


class citra_agent_report(C.Structure):
    _fields_ = [("size", C.c_size_t), ("id", C.c_uint64), ("state", citra_agent_state), ("mode", C.c_uint32),
                ("waypoints_total", C.c_uint64), ("waypoints_reached", C.c_uint64),
                ("has_target_speed", C.c_bool), ("target_speed", C.c_double),
                ("target_speed_reached", C.c_bool), ("target_speed_ever_reached", C.c_bool),
                ("collision", C.c_bool), ("collided_with", C.c_uint64), ("off_road", C.c_bool),
                ("red_light", C.c_bool), ("collision_steps", C.c_uint64), ("off_road_steps", C.c_uint64),
                ("red_light_violations", C.c_uint64), ("collision_events", C.c_uint64),
                ("off_road_events", C.c_uint64)]


class citra_event(C.Structure):
    _fields_ = [("size", C.c_size_t), ("step", C.c_uint64), ("agent", C.c_uint64), ("kind", C.c_uint32),
                ("other_agent", C.c_uint64), ("index", C.c_size_t)]


# Lanes, locations, spawns and routes (issue 12). Structs that carry a
# leading `size` must have it set to ctypes.sizeof(...) by the caller.
class citra_lane_info(C.Structure):
    _fields_ = [("size", C.c_size_t), ("width", C.c_double), ("length", C.c_double), ("speed_limit", C.c_double),
                ("point_count", C.c_size_t), ("successor_count", C.c_size_t), ("predecessor_count", C.c_size_t),
                ("has_left", C.c_bool), ("left", C.c_size_t), ("has_right", C.c_bool), ("right", C.c_size_t)]


class citra_pose(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double), ("heading", C.c_double)]


class citra_lane_position(C.Structure):
    _fields_ = [("lane", C.c_size_t), ("s", C.c_double), ("lateral_offset", C.c_double),
                ("heading_difference", C.c_double)]


class citra_box(C.Structure):
    _fields_ = [("x", C.c_double), ("y", C.c_double), ("heading", C.c_double), ("length", C.c_double),
                ("width", C.c_double)]


class citra_light_stop_line(C.Structure):
    _fields_ = [("a", citra_point), ("b", citra_point), ("direction", citra_point)]


class citra_spawn_options(C.Structure):
    _fields_ = [("size", C.c_size_t), ("count", C.c_size_t), ("seed", C.c_uint64), ("min_gap", C.c_double),
                ("use_region", C.c_bool), ("region", citra_bounds), ("speed", C.c_double),
                ("speed_without_limit", C.c_double), ("length", C.c_double), ("width", C.c_double)]


class citra_model_options(C.Structure):
    _fields_ = [("size", C.c_size_t), ("intra_op_threads", C.c_uint32), ("inter_op_threads", C.c_uint32),
                ("parallel_execution", C.c_bool), ("optimization_level", C.c_uint32), ("allow_spinning", C.c_bool)]


class citra_step_profile(C.Structure):
    _fields_ = [("size", C.c_size_t), ("step", C.c_uint64), ("model_agents", C.c_size_t), ("render", C.c_double),
                ("model", C.c_double), ("kinematics_and_checks", C.c_double), ("total", C.c_double),
                ("render_cpu", C.c_double), ("model_cpu", C.c_double), ("kinematics_and_checks_cpu", C.c_double),
                ("total_cpu", C.c_double)]


class citra_light_program_options(C.Structure):
    _fields_ = [("size", C.c_size_t), ("format", C.c_uint32), ("stop_lines_path", C.c_char_p),
                ("left_handed", C.c_bool), ("match_radius", C.c_double), ("offsets", C.POINTER(C.c_double)),
                ("offset_count", C.c_size_t), ("random_start", C.c_bool), ("seed", C.c_uint64)]


STRUCTS = {cls.__name__: cls for cls in (
    citra_map_options, citra_point, citra_polygon, citra_polyline, citra_stop_line, citra_lane, citra_yield_line, citra_map_geometry,
    citra_bounds, citra_model_info, citra_view, citra_scene_config, citra_agent_config, citra_raster_spec,
    citra_agent_state, citra_agent_action, citra_step_timings, citra_agent_report, citra_lane_info, citra_pose, citra_lane_position,
    citra_box, citra_light_stop_line, citra_spawn_options, citra_model_options, citra_step_rules,
    citra_step_profile, citra_light_program_options, citra_event)}


def sized(cls, **fields):
    """A `cls` (a struct with a leading size) with `size` set and `fields` given."""
    return cls(size=C.sizeof(cls), **fields)


def _p(t):
    return C.POINTER(t)


_str = C.c_char_p                  # const char * (NUL-terminated, in)
_buf = _p(C.c_char)                # char * (a caller buffer, out)
_sz, _u32, _u64 = C.c_size_t, C.c_uint32, C.c_uint64
_H = handle_t
_out_H = _p(handle_t)
_S = status_t

# name: (return type, argument types), in the header's order.
FUNCTIONS: dict[str, tuple[object, list]] = {
    "citra_map_options_default": (_S, [_p(citra_map_options)]),
    "citra_map_load_lanelet2": (_S, [_str, _p(citra_map_options), _out_H]),
    "citra_map_load_sumo": (_S, [_str, _p(citra_map_options), _out_H]),
    "citra_map_load_json": (_S, [_str, _p(citra_map_options), _out_H]),
    "citra_map_from_geometry": (_S, [_p(citra_map_geometry), _p(citra_map_options), _out_H]),
    "citra_map_free": (_S, [_H]),
    "citra_map_bounds": (_S, [_H, _p(citra_bounds)]),
    "citra_map_light_count": (_S, [_H, _p(_sz)]),
    "citra_map_light_id": (_S, [_H, _sz, _buf, _sz, _p(_sz)]),
    "citra_map_save_json": (_S, [_H, _str]),
    "citra_map_lane_count": (_S, [_H, _p(_sz)]),
    "citra_map_lane_info": (_S, [_H, _sz, _p(citra_lane_info)]),
    "citra_map_lane_points": (_S, [_H, _sz, _p(citra_point), _sz, _p(_sz)]),
    "citra_map_lane_successors": (_S, [_H, _sz, _p(_sz), _sz, _p(_sz)]),
    "citra_map_lane_predecessors": (_S, [_H, _sz, _p(_sz), _sz, _p(_sz)]),
    "citra_map_lane_id": (_S, [_H, _sz, _buf, _sz, _p(_sz)]),
    "citra_map_lane_find": (_S, [_H, _str, _p(_sz)]),
    "citra_map_lane_pose_at": (_S, [_H, _sz, C.c_double, _p(citra_pose)]),
    "citra_map_nearest_lane": (_S, [_H, _p(citra_pose), C.c_double, _p(citra_lane_position)]),
    "citra_map_point_on_road": (_S, [_H, C.c_double, C.c_double, _p(C.c_bool)]),
    "citra_map_box_on_road": (_S, [_H, _p(citra_box), _p(C.c_bool)]),
    "citra_map_light_stop_lines": (_S, [_H, _sz, _p(citra_light_stop_line), _sz, _p(_sz)]),
    "citra_map_light_position": (_S, [_H, _sz, _p(citra_point)]),
    "citra_spawn_options_default": (_S, [_p(citra_spawn_options)]),
    "citra_map_sample_spawns": (_S, [_H, _p(citra_spawn_options), _p(citra_agent_state), _p(_sz), _sz, _p(_sz)]),
    "citra_map_route_lanes": (_S, [_H, _sz, C.c_double, _sz, C.c_double, C.c_double, _p(citra_point), _sz, _p(_sz)]),
    "citra_map_route_poses": (_S, [_H, _p(citra_pose), _p(citra_pose), C.c_double, _p(citra_point), _sz, _p(_sz)]),
    "citra_map_route_random": (_S, [_H, _p(citra_pose), C.c_double, _u64, C.c_double, _p(citra_point), _sz, _p(_sz)]),
    "citra_map_fit_view": (_S, [_H, _p(citra_bounds), _u32, _u32, _u32, _p(citra_view)]),
    "citra_light_program_options_default": (_S, [_p(citra_light_program_options)]),
    "citra_map_load_light_programs": (_S, [_H, _str, _p(citra_light_program_options), _out_H]),
    "citra_map_light_program_count": (_S, [_H, _p(_sz)]),
    "citra_map_light_program_of": (_S, [_H, _sz, _p(_sz)]),
    "citra_map_light_states_at": (_S, [_H, C.c_double, _p(_u32), _sz]),
    "citra_map_save_light_programs": (_S, [_H, _str]),
    "citra_model_load_default": (_S, [_out_H]),
    "citra_model_load_file": (_S, [_str, _out_H]),
    "citra_model_load_bytes": (_S, [_p(C.c_uint8), _sz, _out_H]),
    "citra_model_free": (_S, [_H]),
    "citra_model_get_info": (_S, [_H, _p(citra_model_info)]),
    "citra_model_variant": (_S, [_H, _buf, _sz, _p(_sz)]),
    "citra_model_channel_name": (_S, [_H, _sz, _buf, _sz, _p(_sz)]),
    "citra_model_options_default": (_S, [_p(citra_model_options)]),
    "citra_model_load_default_with_options": (_S, [_p(citra_model_options), _out_H]),
    "citra_model_load_file_with_options": (_S, [_str, _p(citra_model_options), _out_H]),
    "citra_model_load_bytes_with_options": (_S, [_p(C.c_uint8), _sz, _p(citra_model_options), _out_H]),
    "citra_model_get_options": (_S, [_H, _p(citra_model_options)]),
    "citra_scene_birdview_len": (_S, [_H, _p(_sz)]),
    "citra_scene_render_birdview": (_S, [_H, _u64, _p(C.c_float), _sz]),
    "citra_scene_render_birdviews": (_S, [_H, _p(_u64), _sz, _p(C.c_float), _sz]),
    "citra_scene_render_topdown": (_S, [_H, _p(citra_view), _p(C.c_uint8), _sz]),
    "citra_scene_write_png": (_S, [_H, _p(citra_view), _str]),
    "citra_version": (_str, []),
    "citra_runtime_init": (_S, [_str]),
    "citra_runtime_path": (_S, [_buf, _sz, _p(_sz)]),
    "citra_contract_json": (_S, [_buf, _sz, _p(_sz)]),
    "citra_scene_config_default": (_S, [_p(citra_scene_config)]),
    "citra_agent_config_default": (_S, [_p(citra_agent_config)]),
    "citra_scene_new": (_S, [_H, _H, _p(citra_scene_config), _out_H]),
    "citra_scene_new_render_only": (_S, [_H, _p(citra_raster_spec), _p(citra_scene_config), _out_H]),
    "citra_scene_free": (_S, [_H]),
    "citra_scene_add_agent": (_S, [_H, _p(citra_agent_config), _p(citra_agent_state), _u32, _p(_u64)]),
    "citra_scene_remove_agent": (_S, [_H, _u64]),
    "citra_scene_set_agent_state": (_S, [_H, _u64, _p(citra_agent_state)]),
    "citra_scene_set_agent_states": (_S, [_H, _p(_u64), _p(citra_agent_state), _sz]),
    "citra_scene_set_light_states": (_S, [_H, _p(_u32), _sz]),
    "citra_scene_set_control_mode": (_S, [_H, _u64, _u32]),
    "citra_scene_set_agent_action": (_S, [_H, _u64, _p(citra_agent_action)]),
    "citra_scene_set_agent_actions": (_S, [_H, _p(_u64), _p(citra_agent_action), _sz]),
    "citra_scene_get_agent_action": (_S, [_H, _u64, _p(citra_agent_action)]),
    "citra_scene_set_waypoints": (_S, [_H, _u64, _p(citra_point), _sz]),
    "citra_scene_set_target_speed": (_S, [_H, _u64, C.c_double]),
    "citra_scene_clear_target_speed": (_S, [_H, _u64]),
    "citra_scene_set_light_state": (_S, [_H, _str, _u32]),
    "citra_scene_run_light_programs": (_S, [_H, C.c_bool]),
    "citra_scene_step": (_S, [_H, _p(citra_step_timings)]),
    "citra_scene_last_step_profile": (_S, [_H, _p(citra_step_profile)]),
    "citra_scene_counts": (_S, [_H, _p(_u64), _p(_sz)]),
    "citra_scene_step_many": (_S, [_p(_H), _sz, _sz, _p(_S)]),
    "citra_scene_get_step_rules": (_S, [_H, _p(citra_step_rules)]),
    "citra_scene_set_latent_scale": (_S, [_H, C.c_double]),
    "citra_scene_get_latent_scale": (_S, [_H, _p(C.c_double)]),
    "citra_scene_get_agent": (_S, [_H, _u64, _p(citra_agent_report)]),
    "citra_scene_get_agents": (_S, [_H, _p(citra_agent_report), _sz, _sz, _p(_sz)]),
    "citra_scene_events": (_S, [_H, _p(citra_event), _sz, _sz, _p(_sz)]),
    "citra_scene_get_recurrent_state": (_S, [_H, _u64, _p(C.c_float), _sz]),
    "citra_scene_set_recurrent_state": (_S, [_H, _u64, _p(C.c_float), _sz]),
    "citra_status_str": (_str, [_u32]),
    "citra_last_error_message": (_str, []),
    "citra_last_error": (_S, [_buf, _sz, _p(_sz)]),
}


def declare(lib: C.CDLL) -> None:
    """Sets restype and argtypes of every function on a loaded library."""
    for name, (restype, argtypes) in FUNCTIONS.items():
        f = getattr(lib, name)
        f.restype = restype
        f.argtypes = argtypes
