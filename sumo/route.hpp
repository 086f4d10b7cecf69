// sumo/route.hpp: waypoints along a SUMO vehicle's route, for sumo/cosim.cpp
// (included after the backend's `namespace S = libsumo | libtraci`).
//
// From where the car is: on each edge of its route the lane that connects to
// the next edge (nearest in index to the current one; a lane change half-way
// along the edge), then the internal lanes of that connection, so turns
// follow SUMO's junction geometry; to 1 m before the route's end, or to the
// car's next stop (its lane, towards the stop's end position). Resampled
// every `spacing` metres, each point with the speed limit of its lane.
//
// Before a stop the waypoints end early and slow down: SUMO's stop positions
// are for the front bumper, the waypoints for the box centre, a waypoint
// counts as reached anywhere within the model's radius, and SUMO refuses (with
// an error from its simulation step) a stop its car has already passed. So the
// last waypoint lies `half_length + radius + kStopRoom` before the stop's end
// position, and the speed limits there allow for braking at `kStopDecel` to
// the stop: the car is handed back a few metres before the stop, slow enough
// for SUMO to do the stop. Each point carries its path length to the stop
// (`to_end`), so the co-simulation can tell when SUMO must take over
// without repeating this rule.
#ifndef CITRA_SUMO_ROUTE_HPP
#define CITRA_SUMO_ROUTE_HPP

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

namespace citra {
namespace sumo {

struct RoutePoint {
  double x, y;
  double speed_limit;  // of the lane the point lies on, m/s
  double to_end;       // path length from here to the plan's end: the stop's end position, or the route's end
};

struct RoutePlan {
  std::vector<RoutePoint> points;
  std::vector<std::string> edges;  // the route's edges the points run along (junctions not listed)
  bool ends_at_stop = false;
};

namespace route_detail {

// m/s^2: the deceleration the speed limits before a stop allow for (gentle;
// SUMO's default vType decelerates at 4.5).
constexpr double kStopDecel = 2.0;
// Metres between the front bumper and the stop's end position when the last
// waypoint is reached at the far edge of its radius: room for SUMO to stop.
constexpr double kStopRoom = 3.0;

// Appends lane `lane`'s shape from arc position `from` to `to`.
inline void append_lane(const std::string& lane, double from, double to, std::vector<RoutePoint>& out) {
  const double limit = S::Lane::getMaxSpeed(lane);
  const auto shape = S::Lane::getShape(lane).value;
  double s = 0;
  for (size_t i = 0; i < shape.size(); i++) {
    double seg = 0;
    if (i > 0) seg = std::hypot(shape[i].x - shape[i - 1].x, shape[i].y - shape[i - 1].y);
    if (i > 0 && s + seg > to) {  // the part of this segment up to `to`
      const double u = seg > 0 ? (to - s) / seg : 0;
      if (to >= from) out.push_back({shape[i - 1].x + u * (shape[i].x - shape[i - 1].x),
                                     shape[i - 1].y + u * (shape[i].y - shape[i - 1].y), limit, 0});
      return;
    }
    s += seg;
    if (s >= from) out.push_back({shape[i].x, shape[i].y, limit, 0});
  }
}

inline int lane_index(const std::string& lane) { return std::atoi(lane.substr(lane.rfind('_') + 1).c_str()); }

// The lane of `edge` to take towards `next_edge`; fills `via` / `to` with the link.
inline std::string pick_lane(const std::string& edge, const std::string& next_edge, int prefer, std::string& via,
                             std::string& to) {
  const int n = S::Edge::getLaneNumber(edge);
  int best = -1;
  for (int k = 0; k < n; k++) {
    const std::string lane = edge + "_" + std::to_string(k);
    for (const auto& link : S::Lane::getLinks(lane)) {
      if (S::Lane::getEdgeID(link.approachedLane) == next_edge &&
          (best < 0 || std::abs(k - prefer) < std::abs(best - prefer))) {
        best = k;
        via = link.approachedInternal;
        to = link.approachedLane;
      }
    }
  }
  return best < 0 ? "" : edge + "_" + std::to_string(best);
}

}  // namespace route_detail

// `half_length`: centre to front bumper; `radius`: the model's waypoint radius.
inline RoutePlan plan_route(const std::string& veh, double spacing, const libsumo::TraCINextStopData* stop,
                            double half_length, double radius) {
  using namespace route_detail;
  RoutePlan plan;
  const auto route = S::Vehicle::getRoute(veh);
  int idx = std::max(0, S::Vehicle::getRouteIndex(veh));
  std::string lane = S::Vehicle::getLaneID(veh);
  double pos = std::max(0.0, S::Vehicle::getLanePosition(veh));
  if (!lane.empty() && lane[0] == ':') {  // on a junction: start on the next edge, not back on this one
    lane.clear();
    if (idx + 1 < int(route.size())) idx++;
  }
  std::string stop_edge = stop && !stop->lane.empty() ? S::Lane::getEdgeID(stop->lane) : "";
  std::vector<RoutePoint> dense;
  bool at_stop = false;
  for (size_t k = size_t(idx); k < route.size(); k++) {
    const std::string& edge = route[k];
    plan.edges.push_back(edge);
    if (lane.empty() || S::Lane::getEdgeID(lane) != edge) lane = edge + "_0", pos = 0;
    if (edge == stop_edge && stop->endPos >= pos) {  // the next stop: its lane, to its end position
      if (stop->lane != lane) pos += 0.5 * std::max(0.0, stop->endPos - pos);
      append_lane(stop->lane, pos, stop->endPos, dense);
      at_stop = true;
      break;
    }
    std::string via, to;
    if (k + 1 < route.size()) {
      std::string pick = pick_lane(edge, route[k + 1], lane_index(lane), via, to);
      if (pick.empty()) break;  // no connection: the route ends here for us
      if (pick != lane) pos += 0.5 * std::max(0.0, S::Lane::getLength(pick) - pos);  // change lanes mid-edge
      lane = pick;
    }
    append_lane(lane, pos, 1e18, dense);
    for (int guard = 0; !via.empty() && via[0] == ':' && guard < 8; guard++) {  // internal lanes, chained
      append_lane(via, 0, 1e18, dense);
      std::string next;
      for (const auto& l : S::Lane::getLinks(via))
        if (!l.approachedLane.empty() && l.approachedLane[0] == ':') next = l.approachedLane;
      via = next;
    }
    lane = to;
    pos = 0;
  }
  if (dense.size() < 2) return plan;
  // Resample every `spacing` metres; end 1 m before the route's end, or well before the stop.
  double total = 0;
  for (size_t i = 1; i < dense.size(); i++) total += std::hypot(dense[i].x - dense[i - 1].x, dense[i].y - dense[i - 1].y);
  const double end = total - (at_stop ? half_length + radius + kStopRoom : 1.0);
  plan.ends_at_stop = at_stop;
  if (end <= 0) return plan;  // already (nearly) there: nothing to follow
  double next = std::min(spacing, end), s = 0;
  for (size_t i = 1; i < dense.size() && next <= end + 1e-9; i++) {
    const double dx = dense[i].x - dense[i - 1].x, dy = dense[i].y - dense[i - 1].y;
    const double seg = std::hypot(dx, dy);
    while (seg > 0 && next <= s + seg && next <= end + 1e-9) {
      const double u = (next - s) / seg;
      double limit = dense[i].speed_limit;
      if (at_stop) limit = std::min(limit, std::sqrt(2.0 * kStopDecel * std::max(0.0, total - next - half_length)));
      plan.points.push_back({dense[i - 1].x + u * dx, dense[i - 1].y + u * dy, limit, total - next});
      if (next >= end) next = end + 1;
      else next = std::min(next + spacing, end);
    }
    s += seg;
  }
  return plan;
}

}  // namespace sumo
}  // namespace citra

#endif  // CITRA_SUMO_ROUTE_HPP
