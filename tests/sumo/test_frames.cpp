// Tests citra::sumo (include/citra.hpp): SUMO's frame (front bumper,
// navigational degrees) <-> control-itra's (box centre, radians CCW from +x).
// Needs libcitra only for citra_status_str (the header's check()).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "citra.hpp"

static int failures = 0;
#define EXPECT_NEAR(a, b, tol)                                                          \
  do {                                                                                  \
    double a_ = (a), b_ = (b);                                                          \
    if (!(std::fabs(a_ - b_) <= (tol))) {                                               \
      std::fprintf(stderr, "%s:%d: %s = %.9f, expected %.9f\n", __FILE__, __LINE__, #a, \
                   a_, b_);                                                             \
      failures++;                                                                       \
    }                                                                                   \
  } while (0)

static double angle_diff(double a, double b) {  // degrees, wrapped to [-180, 180]
  return std::remainder(a - b, 360.0);
}

int main() {
  using namespace citra::sumo;
  const double pi = kPi;
  // Navigational degrees -> heading: north, east, south, west.
  EXPECT_NEAR(heading_from_angle(0), pi / 2, 1e-12);
  EXPECT_NEAR(heading_from_angle(90), 0, 1e-12);
  EXPECT_NEAR(heading_from_angle(180), -pi / 2, 1e-12);
  EXPECT_NEAR(heading_from_angle(270), pi, 1e-12);    // (-pi, pi]: west is +pi
  EXPECT_NEAR(heading_from_angle(-90), pi, 1e-12);
  EXPECT_NEAR(heading_from_angle(45), pi / 4, 1e-12);
  EXPECT_NEAR(heading_from_angle(450), 0, 1e-12);
  // Heading -> navigational degrees in [0, 360).
  EXPECT_NEAR(angle_from_heading(0), 90, 1e-12);
  EXPECT_NEAR(angle_from_heading(pi / 2), 0, 1e-12);
  EXPECT_NEAR(angle_from_heading(pi), 270, 1e-12);
  EXPECT_NEAR(angle_from_heading(-pi / 2), 180, 1e-12);
  EXPECT_NEAR(angle_from_heading(3 * pi / 4), 315, 1e-12);
  EXPECT_NEAR(angle_from_heading(2 * pi + 0.1), angle_from_heading(0.1), 1e-9);

  // Front bumper -> centre: a 5 m car heading east with its front at (10, 2)
  // has its centre at (7.5, 2); heading north with front (0, 0): (0, -2.5).
  citra_agent_state s = state_from_sumo(10, 2, 90, 7, 5);
  EXPECT_NEAR(s.x, 7.5, 1e-12);
  EXPECT_NEAR(s.y, 2, 1e-12);
  EXPECT_NEAR(s.heading, 0, 1e-12);
  EXPECT_NEAR(s.speed, 7, 0);
  s = state_from_sumo(0, 0, 0, 0, 5);
  EXPECT_NEAR(s.x, 0, 1e-12);
  EXPECT_NEAR(s.y, -2.5, 1e-12);
  // North-east (45 deg), 4 m: centre 2 m back along (sqrt .5, sqrt .5).
  s = state_from_sumo(0, 0, 45, 1, 4);
  EXPECT_NEAR(s.x, -std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(s.y, -std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(state_from_sumo(0, 0, 0, -0.01, 4).speed, 0, 0);  // SUMO's tiny negatives

  // Centre -> front bumper, and round trips both ways.
  citra_agent_state c{};
  c.x = 100;
  c.y = -50;
  c.heading = pi;  // west
  FrontPose f = front_from_state(c, 4.5);
  EXPECT_NEAR(f.x, 97.75, 1e-12);
  EXPECT_NEAR(f.y, -50, 1e-12);
  EXPECT_NEAR(f.angle, 270, 1e-12);

  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> pos(-5000, 5000), ang(0, 360), len(2, 20);
  for (int i = 0; i < 10000; i++) {
    double x = pos(rng), y = pos(rng), a = ang(rng), l = len(rng);
    citra_agent_state st = state_from_sumo(x, y, a, 3, l);
    FrontPose back = front_from_state(st, l);
    EXPECT_NEAR(back.x, x, 1e-9);
    EXPECT_NEAR(back.y, y, 1e-9);
    EXPECT_NEAR(angle_diff(back.angle, a), 0, 1e-9);
    // The centre is L/2 behind the front along the heading.
    EXPECT_NEAR(std::hypot(x - st.x, y - st.y), l / 2, 1e-9);
    EXPECT_NEAR(std::remainder(heading_from_angle(angle_from_heading(st.heading)) - st.heading, 2 * pi), 0,
                1e-12);
  }

  // Signal characters.
  const char* chars = "rRsyuGgoO";
  const citra_light_state want[] = {CITRA_LIGHT_STATE_RED,    CITRA_LIGHT_STATE_RED,    CITRA_LIGHT_STATE_RED,
                                    CITRA_LIGHT_STATE_YELLOW, CITRA_LIGHT_STATE_YELLOW, CITRA_LIGHT_STATE_GREEN,
                                    CITRA_LIGHT_STATE_GREEN,  CITRA_LIGHT_STATE_OFF,    CITRA_LIGHT_STATE_OFF};
  for (int i = 0; chars[i]; i++) {
    if (light_from_char(chars[i]) != want[i]) {
      std::fprintf(stderr, "light_from_char('%c') = %d, expected %d\n", chars[i], light_from_char(chars[i]),
                   want[i]);
      failures++;
    }
  }

  // The error path of the wrapper: a bad file gives citra::Error with a message.
  try {
    citra::Map::load_sumo("/nonexistent/x.net.xml");
    std::fprintf(stderr, "expected citra::Error\n");
    failures++;
  } catch (const citra::Error& e) {
    if (e.status() != CITRA_STATUS_IO) {
      std::fprintf(stderr, "status %d, expected CITRA_STATUS_IO: %s\n", e.status(), e.what());
      failures++;
    }
  }

  if (failures) {
    std::fprintf(stderr, "test_frames: %d failures\n", failures);
    return 1;
  }
  std::printf("test_frames: SUMO frame conversions OK\n");
  return 0;
}
